"""``make bench``: the paper run's real-time factor, with and without logging, and the physics
ceiling (pybullet stepping the torque-controlled Panda alone); whole processes against the
physics floor, peak memory (bench_process.py); the growth with the run's length
(bench_growth.py). Medians of repeated runs."""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from time import perf_counter

import numpy as np

from clhbvs._pybullet import pb
from clhbvs.bench_growth import growth_bench, print_growth
from clhbvs.bench_process import peak_memory, print_process, whole_process
from clhbvs.bench_writers import measure as measure_writers
from clhbvs.bench_writers import print_report as print_writers
from clhbvs.camera import project, tag_facing_camera
from clhbvs.config_io import load_config
from clhbvs.control import Gains, hbvs_law
from clhbvs.estimators import Data, Tick, make_estimator
from clhbvs.experiment import run_experiment
from clhbvs.frames import rotvec_to_matrix
from clhbvs.measurement import HomographyMeasurer, extended_errors
from clhbvs.physics_floor import step_alone
from clhbvs.recording.sink import FanOut, Sink
from clhbvs.robot import Panda, tag_mount
from clhbvs.runner import LIVE_FLUSH_S, run_to_dir
from clhbvs.setup import build_setup
from clhbvs.trajectory import desired_features_many
from clhbvs.viewer import serve_live
from clhbvs.vision.detect import TagDetector
from clhbvs.vision.render import Renderer, SensorModel, apply_sensor
from clhbvs.vision.tag import make_texture

ROOT = Path(__file__).resolve().parent.parent


class _NullSink(Sink):
    """Discards everything: the loop's cost without logging."""


class _TimedSink(Sink):
    """Forwards to a sink and accumulates the time spent inside it (logging's own cost,
    measured in the same run as the loop, so machine noise cancels); no closure a call, so
    that the timing adds little of its own."""

    def __init__(self, inner: Sink):
        self.inner = inner
        self.seconds = 0.0

    def write(self, record) -> None:
        t0 = perf_counter()
        self.inner.write(record)
        self.seconds += perf_counter() - t0

    def end_tick(self, t: float) -> None:
        t0 = perf_counter()
        self.inner.end_tick(t)
        self.seconds += perf_counter() - t0

    def close(self) -> None:
        t0 = perf_counter()
        self.inner.close()
        self.seconds += perf_counter() - t0


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def vision_bench(n: int = 200) -> dict:
    """Corner accuracy and cost of one 640×480 frame (synthesis + detection), tag ≈ 80 px."""
    cfg = load_config(ROOT / "configs" / "paper.yaml")
    K = np.array(cfg.camera.K)
    s = cfg.robot.tag.size_m
    _, P = tag_mount(s, cfg.robot.tag.center_in_hand_m)  # the tag's points in its own frame
    R0 = tag_facing_camera(np.eye(3, 4))  # R_cam_tag of a tag facing the camera
    rend = Renderer(K, cfg.camera.width_px, cfg.camera.height_px, make_texture(s))
    det_clean, det_noisy = TagDetector(), TagDetector()
    sensor = SensorModel(cfg.camera.sensor.noise_std_gray)
    rng = np.random.default_rng(0)
    err_clean, err_noisy, cost = [], [], []
    for _ in range(n):
        R = rotvec_to_matrix(rng.normal(scale=0.3, size=3)) @ R0
        t = np.array([rng.uniform(-0.3, 0.2), rng.uniform(-0.2, 0.1), rng.uniform(1.35, 1.6)])
        true, _ = project(K, np.hstack([R, t[:, None]]), P)
        frame = apply_sensor(rend.render(R, t), sensor, rng)
        found = None if frame is None else det_noisy.detect(frame)
        if found is not None:
            err_noisy.append(found - true)
        clean = det_clean.detect(rend.render(R, t))
        if clean is not None:
            err_clean.append(clean - true)
    # cost in operation: a moving tag at 30 Hz, the detector tracking it (as in the control loop)
    det = TagDetector()
    for k in range(n):
        a = 2 * np.pi * k / 90
        R = rotvec_to_matrix(0.2 * np.array([np.sin(a), np.cos(a), 0.5 * np.sin(2 * a)])) @ R0
        t = np.array([0.15 * np.sin(a), 0.1 * np.cos(a), 1.5 + 0.1 * np.sin(a)])
        t0 = time.perf_counter()
        frame = apply_sensor(rend.render(R, t), sensor, rng)
        if frame is not None:
            det.detect(frame)
        cost.append(time.perf_counter() - t0)
    return {
        "frames": n,
        "corner_rms_px_noise_free": float(np.sqrt(np.mean(np.square(err_clean)))),
        "corner_rms_px_default_noise": float(np.sqrt(np.mean(np.square(err_noisy)))),
        "default_noise_std_gray": cfg.camera.sensor.noise_std_gray,
        "detected_fraction": len(err_noisy) / n,
        "frame_ms_median": 1e3 * statistics.median(cost),
    }


def tick_bench(n: int = 3000) -> dict:
    """µs per control tick of the controller (image → errors → (25)) and of the estimator
    ((27), (28), (11) and one step of (34) inside the learning window), pybullet excluded."""
    cfg = load_config(ROOT / "configs" / "paper.yaml")
    S = build_setup(cfg)
    lab, world = S.lab, S.world
    client = pb.connect(pb.DIRECT)
    try:
        robot = Panda(client, 1.0 / cfg.physics_hz, world.T_hand_tag)
        robot.reset(np.array(cfg.robot.q0))
        q9, qd9 = robot.joint_state()
        kin = robot.kinematics(q9)
    finally:
        pb.disconnect(client)
    K, gains = lab.K, Gains.of(cfg.controller)
    live = cfg.estimator.model_copy(update={"t_e_s": 1e9})  # T_e never reached: window live
    est = make_estimator(live, lab.theta0, lab.d34, 1.0 / cfg.camera.fps)
    meas = HomographyMeasurer(K, lab.p_ref)
    meas.n_r = lab.n_r
    pix0, _ = project(K, world.D, kin.bx[:3] + lab.P_tag @ kin.R_base_tag.T)
    rng = np.random.default_rng(0)
    t_ctrl, t_est = [], []
    qd = rng.normal(0, 0.1, 7)
    t0 = time.perf_counter()  # the reference generator, run ahead of the loop as in the runs
    poses = lab.trajectory.sample_many([k / 30 for k in range(n)])
    desired = desired_features_many(
        K, lab.D_desired, lab.P_tag, poses, lab.R_cam_tag_ref, lab.z_ref
    )
    t_ref = (time.perf_counter() - t0) / n
    for k in range(n):
        pix = pix0 + rng.normal(0, 0.2, pix0.shape)
        d = desired[k]
        t0 = time.perf_counter()
        m = meas.measure(pix)
        e_v, e_w = extended_errors(pix[0], m.alpha, m.vartheta, d.p_ed, d.vartheta_d)
        D_hat = np.append(est.theta_hat, est.d34).reshape(3, 4)
        law = hbvs_law(
            K, D_hat, gains, pix[0], kin.bx, kin.J_v, kin.J_w, e_v, e_w, m.vartheta, d.pdot_ed,
            d.varthetadot_d,
        )  # fmt: skip
        t1 = time.perf_counter()
        tick = Tick(k / 30, pix, K, lab.P_tag, kin, kin, qd, e_v, law, est.d34)
        est.step(k / 30, Data.provide(est.data, tick))
        t2 = time.perf_counter()
        t_ctrl.append(t1 - t0)
        t_est.append(t2 - t1)
    return {
        "controller_us": 1e6 * statistics.median(t_ctrl),
        "estimator_us": 1e6 * statistics.median(t_est),
        "reference_generation_us": 1e6 * t_ref,
        "controller_plus_estimator_us": 1e6
        * (statistics.median(t_ctrl) + statistics.median(t_est)),
    }


def sweep_bench(jobs: int = 8, duration_s: float = 100.0, repeats: int = 3) -> dict:
    """Throughput of ``clhbvs sweep`` with 1 (in-process) and 2 local worker processes (spawn
    start-up included); 1 and 2 workers alternate within each repeat, medians reported."""
    from clhbvs.sweep import run_sweep

    walls: dict[int, list[float]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        spec = {
            "base": str(ROOT / "configs" / "paper.yaml"),
            "name": "bench",
            "set": [f"duration_s={duration_s}"],
            "grid": {"seed": list(range(jobs))},
        }
        p = Path(tmp) / "s.yaml"
        p.write_text(json.dumps(spec), encoding="utf-8")
        for i in range(repeats):
            print(f"sweep repeat {i + 1}/{repeats} …", file=sys.stderr, flush=True)
            for w in (1, 2):
                t0 = time.perf_counter()
                run_sweep(p, Path(tmp) / f"r{i}w{w}", workers=w)
                walls[w].append(time.perf_counter() - t0)
    out: dict = {
        f"workers_{w}": {
            "wall_s": statistics.median(v),
            "wall_s_all": v,
            "jobs_per_min": 60 * jobs / statistics.median(v),
        }
        for w, v in walls.items()
    }
    ratios = [a / b for a, b in zip(walls[1], walls[2])]
    out["speedup_2_vs_1"] = statistics.median(ratios)
    out["speedup_all"] = ratios
    out["jobs"], out["job_sim_s"], out["repeats"] = jobs, duration_s, repeats
    return out


def _timed(walls: dict, key: str, fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    walls[key].append(time.perf_counter() - t0)
    return out


def _logged_runs(i: int, cfg, setup, tmp: str, server, walls: dict, in_sink: dict) -> None:
    """The paper run into MCAP, MCAP + Rerun (as `clhbvs run` writes it: its recorder in a
    process of its own, waited for at the end), and MCAP + Rerun + a live stream (by the same
    process, as `clhbvs run --live` makes it)."""
    from clhbvs.recording.mcap_log import McapLog
    from clhbvs.recording.rerun_child import RerunInChild, Stream, tee

    for key, rerun in (("closed loop + MCAP", False), ("closed loop + MCAP + Rerun", True)):
        t0 = time.perf_counter()
        child = RerunInChild(Path(tmp) / f"b{i}.rrd", cfg, setup, f"b{i}") if rerun else None
        give = tee([child] if child is not None else [])
        sinks: list[Sink] = [McapLog(Path(tmp) / f"b{i}.mcap", "bench", tee=give)]
        if child is not None:
            sinks.append(child)
        timed = _TimedSink(FanOut(sinks))
        timed.seconds = time.perf_counter() - t0  # opening the outputs counts too
        run_experiment(cfg, timed, setup)
        timed.close()
        if child is not None:
            t1 = time.perf_counter()
            if why := child.wait():
                raise RuntimeError(f"the Rerun recorder failed: {why}")
            timed.seconds += time.perf_counter() - t1  # none of it overlaps anything here
        walls[key].append(time.perf_counter() - t0)
        in_sink[key].append(timed.seconds / (walls[key][-1] - timed.seconds))
    t0 = time.perf_counter()  # --live: the file and a stream to a gRPC server nobody watches
    stream = Stream(server.data_url, LIVE_FLUSH_S, float("inf"))
    child = RerunInChild(Path(tmp) / f"l{i}.rrd", cfg, setup, f"l{i}", stream=stream)
    sinks = [McapLog(Path(tmp) / f"l{i}.mcap", "bench", tee=tee([child])), child]
    run_experiment(cfg, FanOut(sinks), setup)
    FanOut(sinks).close()
    for why in (child.wait_file(), child.wait()):
        if why:
            raise RuntimeError(f"the Rerun recorder failed: {why}")
    walls["closed loop + MCAP + Rerun + live (no viewer)"].append(time.perf_counter() - t0)


WALL_KEYS = (
    "physics only",
    "closed loop, no logging",
    "closed loop + MCAP",
    "closed loop + MCAP + Rerun",
    "closed loop + MCAP + Rerun + live (no viewer)",
    "clhbvs run (set-up, loop, logs, metrics)",
    "rendered camera, no logging",
    "rendered camera: clhbvs run",
    "lab.yaml (every lab effect): clhbvs run",
)


def _run(cfg, tmp: str):
    """What `clhbvs run` does after loading the config: the set-up, the run, the metrics."""
    return run_to_dir(cfg, build_setup(cfg), tmp)


def _repeat(i: int, configs: dict, tmp: str, server, walls, in_sink, plot_walls) -> None:
    from clhbvs.report.figures import write_figures
    from clhbvs.report.rundata import load_run

    cfg, setup = configs["paper"]
    walls["physics only"].append(step_alone(cfg))
    _timed(walls, "closed loop, no logging", run_experiment, cfg, _NullSink(), setup)
    _logged_runs(i, cfg, setup, tmp, server, walls, in_sink)
    run_dir, _ = _timed(walls, "clhbvs run (set-up, loop, logs, metrics)", _run, cfg, tmp)
    t0 = time.perf_counter()
    write_figures(load_run(run_dir), run_dir / "figures")
    plot_walls.append(time.perf_counter() - t0)
    cfg_r, setup_r = configs["rendered"]
    _timed(walls, "rendered camera, no logging", run_experiment, cfg_r, _NullSink(), setup_r)
    _timed(walls, "rendered camera: clhbvs run", _run, cfg_r, tmp)
    _timed(walls, "lab.yaml (every lab effect): clhbvs run", _run, configs["lab"][0], tmp)


def measure(repeats: int = 3) -> dict:
    """Every figure of `make bench` (medians of ``repeats``), as a dict; prints nothing but
    progress on stderr."""
    cfg = load_config(ROOT / "configs" / "paper.yaml")
    cfg_r = cfg.model_copy(update={"camera": cfg.camera.model_copy(update={"model": "rendered"})})
    cfg_lab = load_config(ROOT / "configs" / "lab.yaml")
    configs = {
        "paper": (cfg, build_setup(cfg)),
        "rendered": (cfg_r, build_setup(cfg_r)),
        "lab": (cfg_lab, None),
    }
    walls: dict[str, list[float]] = {k: [] for k in WALL_KEYS}
    plot_walls: list[float] = []
    in_sink: dict[str, list[float]] = {"closed loop + MCAP": [], "closed loop + MCAP + Rerun": []}
    with tempfile.TemporaryDirectory() as tmp, serve_live() as server:
        for i in range(repeats):
            print(f"repeat {i + 1}/{repeats} …", file=sys.stderr, flush=True)
            _repeat(i, configs, tmp, server, walls, in_sink, plot_walls)
    return _result(cfg, repeats, walls, in_sink, plot_walls)


def _result(cfg, repeats: int, walls: dict, in_sink: dict, plot_walls: list) -> dict:
    sim = cfg.duration_s
    rows = {
        k: {
            "wall_s_median": statistics.median(v),
            "wall_s_all": v,
            "real_time_factor": sim / statistics.median(v),
        }
        for k, v in walls.items()
    }
    steps = int(round(sim * cfg.physics_hz))
    # logging overhead: time inside the sinks relative to the rest of the same run
    overhead = {k: statistics.median(v) for k, v in in_sink.items()}
    live = "closed loop + MCAP + Rerun + live (no viewer)"
    live_cost = rows[live]["wall_s_median"] / rows["closed loop + MCAP + Rerun"]["wall_s_median"]
    return {
        "sim_duration_s": sim,
        "physics_hz": cfg.physics_hz,
        "control_hz": cfg.camera.fps,
        "physics_us_per_step": 1e6 * rows["physics only"]["wall_s_median"] / steps,
        "repeats": repeats,
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "processor": _cpu_model(),
        },
        "results": rows,
        "logging_overhead_fraction": overhead,
        "live_overhead_fraction": live_cost - 1.0,
        "vision": vision_bench(),
        "tick": tick_bench(),
        "sweep": sweep_bench(),
        "plot_wall_s_median": statistics.median(plot_walls),
        "plot_wall_s_all": plot_walls,
    }


def print_report(result: dict) -> None:
    """The table and lines `make bench` prints, from ``measure``'s result."""
    sim, repeats, rows = result["sim_duration_s"], result["repeats"], result["results"]
    overhead = result["logging_overhead_fraction"]
    print(
        f"\npaper run: {sim:g} s simulated at {result['physics_hz']:g} Hz physics, "
        f"{result['control_hz']:g} Hz control; median of {repeats}"
    )
    print(f"{'':42s} {'wall (s)':>9s} {'× real time':>12s}")
    for k, r in rows.items():
        print(f"{k:42s} {r['wall_s_median']:9.2f} {r['real_time_factor']:12.1f}")
    print(f"physics: {result['physics_us_per_step']:.1f} µs per step")
    for k, v in overhead.items():
        print(
            f"logging overhead, {k}: {100 * v:.1f} % (time inside the writers / rest of the "
            "loop, same run)"
        )
    print(
        f"--live (streaming to a server, no viewer connected): "
        f"+{100 * result['live_overhead_fraction']:.1f} % wall time of the logged run"
    )
    v = result["vision"]
    print(
        f"rendered frame (synthesis + detection): {v['frame_ms_median']:.2f} ms median; "
        f"corner RMS {v['corner_rms_px_noise_free']:.4f} px noise-free, "
        f"{v['corner_rms_px_default_noise']:.4f} px at {v['default_noise_std_gray']:g} grey "
        f"levels ({v['frames']} poses)"
    )
    tk = result["tick"]
    print(
        f"control tick: controller {tk['controller_us']:.0f} µs + estimator "
        f"{tk['estimator_us']:.0f} µs = {tk['controller_plus_estimator_us']:.0f} µs (median)"
    )
    sw = result["sweep"]
    print(
        f"sweep of {sw['jobs']} × {sw['job_sim_s']:g} s jobs: 1 worker "
        f"{sw['workers_1']['wall_s']:.1f} s, 2 workers {sw['workers_2']['wall_s']:.1f} s "
        f"(speed-up {sw['speedup_2_vs_1']:.2f}×; medians of {sw['repeats']})"
    )
    print(f"clhbvs plot (load log + all figures, 2 workers): {result['plot_wall_s_median']:.2f} s")


def writers_bench(repeats: int = 5) -> dict:
    """bench_writers.measure on a paper run of its own: the two MCAP writers side by side."""
    cfg = load_config(ROOT / "configs" / "paper.yaml")
    with tempfile.TemporaryDirectory() as tmp:
        run_dir, _ = run_to_dir(cfg, build_setup(cfg), Path(tmp), rerun=False)
        return measure_writers(run_dir, repeats, "configs/paper.yaml")


def main(repeats: int = 3) -> dict:
    result = measure(repeats)
    result["whole_process"] = whole_process(repeats)
    result["peak_memory"] = peak_memory()
    result["growth"] = growth_bench(repeats)
    result["writers"] = writers_bench()
    print_report(result)
    print_process(result["whole_process"], result["peak_memory"])
    print_growth(result["growth"])
    print()
    print_writers(result["writers"])
    (ROOT / "bench.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {ROOT / 'bench.json'}")
    return result


def logging_only(repeats: int) -> dict:
    """``python -m clhbvs.bench logging N``: the logged runs alone, N repeats (the logging
    overhead without the rest of the bench around it)."""
    cfg = load_config(ROOT / "configs" / "paper.yaml")
    setup = build_setup(cfg)
    walls: dict[str, list[float]] = {k: [] for k in WALL_KEYS}
    in_sink: dict[str, list[float]] = {"closed loop + MCAP": [], "closed loop + MCAP + Rerun": []}
    with tempfile.TemporaryDirectory() as tmp, serve_live() as server:
        for i in range(repeats):
            print(f"repeat {i + 1}/{repeats} …", file=sys.stderr, flush=True)
            _logged_runs(i, cfg, setup, tmp, server, walls, in_sink)
    for key, fractions in in_sink.items():
        each = ", ".join(f"{100 * f:.1f}" for f in fractions)
        print(f"logging overhead, {key}: {100 * statistics.median(fractions):.1f} % ({each})")
    live = "closed loop + MCAP + Rerun + live (no viewer)"
    ratio = statistics.median(walls[live]) / statistics.median(walls["closed loop + MCAP + Rerun"])
    print(f"--live (no viewer connected): +{100 * (ratio - 1):.1f} % wall time of the logged run")
    return in_sink


if __name__ == "__main__":
    if sys.argv[1:2] == ["logging"]:
        logging_only(int(sys.argv[2]) if len(sys.argv) > 2 else 5)
    else:
        main()
