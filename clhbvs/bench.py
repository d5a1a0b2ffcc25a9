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


def main(repeats: int = 3) -> dict:
    cfg = load_config(ROOT / "configs" / "paper.yaml")
    setup = build_setup(cfg)
    sim = cfg.duration_s
    walls = {"physics only": [], "closed loop, no logging": [], "closed loop + MCAP (clhbvs run)": []}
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
        "plot_wall_s_median": statistics.median(plot_walls),
        "plot_wall_s_all": plot_walls,
    }
    print(f"\npaper run: {sim:g} s simulated at {cfg.physics_hz:g} Hz physics, "
          f"{cfg.camera.fps:g} Hz control; median of {repeats}")
    print(f"{'':34s} {'wall (s)':>9s} {'× real time':>12s}")
    for k, r in rows.items():
        print(f"{k:34s} {r['wall_s_median']:9.2f} {r['real_time_factor']:12.1f}")
    print(f"physics: {result['physics_us_per_step']:.1f} µs per step")
    print(f"clhbvs plot (load log + all figures, 2 workers): "
          f"{result['plot_wall_s_median']:.2f} s")
    (ROOT / "bench.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {ROOT / 'bench.json'}")
    return result


if __name__ == "__main__":
    main()
