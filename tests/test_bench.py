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
