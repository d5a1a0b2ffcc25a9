"""The benchmark code keeps working (its figures are measured by `make bench`, never asserted on
time here): small versions of its parts run and give sane, finite results."""

import math

import pytest

from clhbvs.bench import tick_bench, vision_bench

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures


def test_tick_bench_runs_the_real_ticks():
    r = tick_bench(n=30)
    for k in ("controller_us", "estimator_us", "reference_generation_us"):
        assert math.isfinite(r[k]) and r[k] > 0
    assert math.isclose(r["controller_plus_estimator_us"], r["controller_us"] + r["estimator_us"])


def test_vision_bench_detects_corners_accurately():
    r = vision_bench(n=6)
    assert r["frames"] == 6
    assert r["corner_rms_px_noise_free"] < 0.05 and r["corner_rms_px_default_noise"] < 0.05
    assert math.isfinite(r["frame_ms_median"]) and r["frame_ms_median"] > 0


def test_the_physics_floor_replays_the_runs_own_motion_to_the_bit(tmp_path):
    """physics_floor: the logged q̇_c of a run (commands_of), held one control period each on
    a robot of its own, put every joint where the run's log says it was at each tick."""
    import numpy as np
    from conftest import tiny_dict

    from clhbvs._pybullet import pb
    from clhbvs.config_io import build_config
    from clhbvs.physics_floor import commands_of, floor_robot
    from clhbvs.recording import topics
    from clhbvs.recording.mcap_log import read_log
    from clhbvs.runner import run_to_dir
    from clhbvs.setup import build_setup

    cfg = build_config(tiny_dict(), "tiny")
    run_dir, m = run_to_dir(cfg, build_setup(cfg), tmp_path, rerun=False)
    commands = commands_of(run_dir)
    q = read_log(run_dir / "log.mcap", only={topics.TICK: ["q"]})[topics.TICK]["q"]
    assert len(commands) == m["n_ticks"] - 1 == len(q) - 1
    assert np.abs(commands).max() > 0.05  # it moves
    client = pb.connect(pb.DIRECT)
    try:
        robot = floor_robot(cfg, client)
        for k, qd_c in enumerate(commands):
            robot.qdot_c = qd_c
            robot.step(cfg.substeps)
            np.testing.assert_array_equal(robot.joint_state()[0][:7], q[k + 1])
    finally:
        pb.disconnect(client)


def test_both_mcap_writers_keep_every_message_and_what_a_kill_left(tmp_path):
    """bench_writers: the run's writer and foxglove-sdk's, on a run's own records, read back
    every message (CRCs checked), give the same bytes twice, and a process SIGKILLed after
    half the chunks leaves exactly those chunks' messages readable."""
    from conftest import tiny_dict

    from clhbvs.bench_writers import WRITERS, measure
    from clhbvs.config_io import build_config
    from clhbvs.runner import run_to_dir
    from clhbvs.setup import build_setup

    cfg = build_config(tiny_dict(), "tiny")
    run_dir, _ = run_to_dir(cfg, build_setup(cfg), tmp_path, rerun=False)
    r = measure(run_dir, repeats=2)
    assert r["chunks_written_before_the_kill"] >= 2 and r["messages_before_the_kill"] > 0
    for k in WRITERS:
        w = r["writers"][k]
        assert w["reads_back_every_message"] and w["same_bytes_twice"], k
        assert w["killed_after_half"]["messages"] == r["messages_before_the_kill"], k
