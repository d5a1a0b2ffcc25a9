"""``make bench``: the paper run's real-time factor, with and without logging, and the physics
ceiling (pybullet stepping the torque-controlled Panda alone). Medians of repeated runs."""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pybullet as pb

from clhbvs.config import load_config
from clhbvs.experiment import build_setup, run_experiment
from clhbvs.report.figures import write_figures
from clhbvs.report.rundata import load_run
from clhbvs.robot import Panda
from clhbvs.runner import run_to_dir

ROOT = Path(__file__).resolve().parent.parent


class _NullSink:
    def write(self, topic: str, t: float, msg: dict) -> None:
        pass

    def write_image(self, topic: str, t: float, data: bytes, fmt: str) -> None:
        pass


def _physics_only(cfg, setup) -> float:
    client = pb.connect(pb.DIRECT)
    try:
        robot = Panda(client, 1.0 / cfg.physics_hz, setup.T_hand_tag, cfg.robot.velocity_gain)
        robot.reset(np.array(cfg.robot.q0))
        n = int(round(cfg.duration_s * cfg.camera.fps))
        t0 = time.perf_counter()
        for _ in range(n):
            robot.step(cfg.substeps)
        return time.perf_counter() - t0
    finally:
        pb.disconnect(client)


def vision_bench(n: int = 200) -> dict:
    """Corner accuracy and cost of one 640×480 frame (synthesis + detection), tag ≈ 80 px."""
    from clhbvs.frames import rotvec_to_matrix
    from clhbvs.vision.detect import TagDetector
    from clhbvs.vision.render import Renderer, SensorModel, apply_sensor
    from clhbvs.vision.tag import make_texture

    cfg = load_config(ROOT / "configs" / "paper.yaml")
    K = np.array(cfg.camera.K)
    s = cfg.robot.tag.size_m
    P = np.array([[0, 0, 0], [s, 0, 0], [s, s, 0], [0, s, 0]], float)
    rend = Renderer(K, cfg.camera.width_px, cfg.camera.height_px, make_texture(s))
    det_clean, det_noisy = TagDetector(), TagDetector()
    sensor = SensorModel(cfg.camera.sensor.noise_std_gray)
    rng = np.random.default_rng(0)
    err_clean, err_noisy, cost = [], [], []
    for _ in range(n):
        R = rotvec_to_matrix(rng.normal(scale=0.3, size=3)) @ np.diag([1.0, -1.0, -1.0])
        t = np.array([rng.uniform(-0.3, 0.2), rng.uniform(-0.2, 0.1), rng.uniform(1.35, 1.6)])
        X = P @ R.T + t
        true = (X @ K.T)[:, :2] / X[:, 2:3]
        found = det_noisy.detect(apply_sensor(rend.render(R, t), sensor, rng))
        if found is not None:
            err_noisy.append(found - true)
        clean = det_clean.detect(rend.render(R, t))
        if clean is not None:
            err_clean.append(clean - true)
    # cost in operation: a moving tag at 30 Hz, the detector tracking it (as in the control loop)
    det = TagDetector()
    R0 = np.diag([1.0, -1.0, -1.0])
    for k in range(n):
        a = 2 * np.pi * k / 90
        R = rotvec_to_matrix(0.2 * np.array([np.sin(a), np.cos(a), 0.5 * np.sin(2 * a)])) @ R0
        t = np.array([0.15 * np.sin(a), 0.1 * np.cos(a), 1.5 + 0.1 * np.sin(a)])
        t0 = time.perf_counter()
        det.detect(apply_sensor(rend.render(R, t), sensor, rng))
        cost.append(time.perf_counter() - t0)
    return {
        "frames": n,
        "corner_rms_px_noise_free": float(np.sqrt(np.mean(np.square(err_clean)))),
        "corner_rms_px_default_noise": float(np.sqrt(np.mean(np.square(err_noisy)))),
        "default_noise_std_gray": cfg.camera.sensor.noise_std_gray,
        "detected_fraction": len(err_noisy) / n,
        "frame_ms_median": 1e3 * statistics.median(cost),
    }


def main(repeats: int = 3) -> dict:
    cfg = load_config(ROOT / "configs" / "paper.yaml")
    setup = build_setup(cfg)
    sim = cfg.duration_s
    walls = {"physics only": [], "closed loop, no logging": [], "closed loop + MCAP (clhbvs run)": [],
             "rendered camera + MCAP": []}
    cfg_r = cfg.model_copy(update={"camera": cfg.camera.model_copy(update={"model": "rendered"})})
    plot_walls: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            print(f"repeat {i + 1}/{repeats} …", file=sys.stderr, flush=True)
            walls["physics only"].append(_physics_only(cfg, setup))
            t0 = time.perf_counter()
            run_experiment(cfg, _NullSink(), setup)
            walls["closed loop, no logging"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            run_dir, _ = run_to_dir(cfg, tmp)
            walls["closed loop + MCAP (clhbvs run)"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            write_figures(load_run(run_dir), run_dir / "figures")
            plot_walls.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            run_to_dir(cfg_r, tmp)
            walls["rendered camera + MCAP"].append(time.perf_counter() - t0)
    rows = {k: {"wall_s_median": statistics.median(v), "wall_s_all": v,
                "real_time_factor": sim / statistics.median(v)} for k, v in walls.items()}
    steps = int(round(sim * cfg.physics_hz))
    result = {
        "sim_duration_s": sim,
        "physics_hz": cfg.physics_hz,
        "physics_us_per_step": 1e6 * rows["physics only"]["wall_s_median"] / steps,
        "repeats": repeats,
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine()},
        "results": rows,
        "vision": vision_bench(),
        "plot_wall_s_median": statistics.median(plot_walls),
        "plot_wall_s_all": plot_walls,
    }
    print(f"\npaper run: {sim:g} s simulated at {cfg.physics_hz:g} Hz physics, "
          f"{cfg.camera.fps:g} Hz control; median of {repeats}")
    print(f"{'':34s} {'wall (s)':>9s} {'× real time':>12s}")
    for k, r in rows.items():
        print(f"{k:34s} {r['wall_s_median']:9.2f} {r['real_time_factor']:12.1f}")
    print(f"physics: {result['physics_us_per_step']:.1f} µs per step")
    v = result["vision"]
    print(f"rendered frame (synthesis + detection): {v['frame_ms_median']:.2f} ms median; "
          f"corner RMS {v['corner_rms_px_noise_free']:.4f} px noise-free, "
          f"{v['corner_rms_px_default_noise']:.4f} px at {v['default_noise_std_gray']:g} grey "
          f"levels ({v['frames']} poses)")
    print(f"clhbvs plot (load log + all figures, 2 workers): "
          f"{result['plot_wall_s_median']:.2f} s")
    (ROOT / "bench.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {ROOT / 'bench.json'}")
    return result


if __name__ == "__main__":
    main()
