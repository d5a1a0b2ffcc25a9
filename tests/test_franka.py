"""The libfranka joint-velocity interface and the joint reading, each in isolation."""

import math

import numpy as np
import pytest
from conftest import tiny_dict

from clhbvs._pybullet import pb
from clhbvs.config_io import build_config
from clhbvs.experiment import run_experiment
from clhbvs.franka import MAX_ACC, MAX_JERK, MAX_VEL, VelocityStream, lowpass
from clhbvs.metrics import theta_rel_error
from clhbvs.recording.records import GroundTruth, TickRecord
from clhbvs.recording.sink import MemorySink
from clhbvs.robot import JointReading, Panda, tag_mount

DT = 1 / 990


def test_published_limits():
    """rate_limiting.h: limits less kLimitEps; velocities also less 3 packets of acceleration."""
    assert MAX_VEL[0] == pytest.approx(2.175 - 1e-3 - 3e-3 * (15 - 1e-3))
    assert MAX_VEL[6] == pytest.approx(2.61 - 1e-3 - 3e-3 * (20 - 1e-3))
    assert MAX_ACC[1] == pytest.approx(7.499) and MAX_JERK[1] == pytest.approx(3749.999)


def test_lowpass_step_response_is_first_order():
    """y_n = 1 − (1 − g)^n for a unit step, g = dt / (dt + 1/(2π f_c))."""
    g = DT / (DT + 1 / (2 * math.pi * 100.0))
    y = 0.0
    for n in range(1, 200):
        y = lowpass(DT, 1.0, y, 100.0)
        assert y == pytest.approx(1 - (1 - g) ** n, rel=1e-12)


@pytest.mark.parametrize("cutoff", [100.0, 1000.0])
def test_stream_never_exceeds_the_limits(rng, cutoff):
    """Steps, sign flips and noise at 30 Hz: the stream's velocity, acceleration and jerk stay
    within the limits (libfranka would reject the motion otherwise)."""
    s = VelocityStream(DT, cutoff_hz=cutoff)
    v_prev, a_prev = [0.0] * 7, [0.0] * 7
    for k in range(30 * 20):
        target = rng.choice([-5.0, 0.0, 5.0], 7) if k % 60 < 30 else rng.normal(0, 3, 7)
        for _ in range(33):
            v = s.next(list(target))
            a = [(v[i] - v_prev[i]) / DT for i in range(7)]
            for i in range(7):
                assert abs(v[i]) <= MAX_VEL[i] + 1e-9
                assert abs(a[i]) <= MAX_ACC[i] + 1e-6
                assert abs((a[i] - a_prev[i]) / DT) <= MAX_JERK[i] * (1 + 1e-9)
            v_prev, a_prev = v, a


def test_stream_passes_a_feasible_command_unchanged():
    """Without the filter, a slow command is sent as it is (the limiter only clips)."""
    s = VelocityStream(DT, cutoff_hz=1000.0)
    for k in range(2000):
        target = [0.3 * math.sin(0.5 * k * DT)] * 7
        assert s.next(target) == pytest.approx(target, abs=1e-12)


def test_joint_reading_noise_and_offsets():
    q9 = np.r_[np.linspace(-1, 1, 7), 0.04, 0.04]
    r = JointReading(1e-3, 2e-3, seed=4)
    T, _ = tag_mount(0.2, [0.07, 0.0, 0.06])
    r.connect(990.0, T)
    try:
        reads = np.array([r.read(q9, None)[0][:7] - q9[:7] for _ in range(4000)])
        assert np.allclose(reads.mean(0), r.offset, atol=5e-5)  # 4σ/√4000 ≈ 6e-5
        assert np.allclose(reads.std(0), 1e-3, rtol=0.05)
        assert 1e-4 < np.abs(r.offset).max() < 1e-2  # drawn once, σ 2e-3
        # the twin's kinematics at the reading equal the simulated robot's at that state
        q, kin = r.read(q9, None)
        c = pb.connect(pb.DIRECT)
        try:
            robot = Panda(c, 1 / 990, T)
            robot.reset(q[:7])
            ref = robot.kinematics(q)
        finally:
            pb.disconnect(c)
        assert np.allclose(kin.bx, ref.bx, atol=1e-12) and np.allclose(kin.J_v, ref.J_v)
    finally:
        r.close()
    assert JointReading(0.0, 0.0, seed=0).read(q9, "kin") == (q9, "kin")  # exact: untouched


def test_loop_with_the_panda_interface_still_learns():
    """tiny run through the libfranka stream with joint noise and offsets: completes, learns."""
    d = tiny_dict()
    d["robot"].update(interface="libfranka", joint_noise_std_rad=1e-4, joint_offset_std_rad=1e-4)
    sink = MemorySink()
    assert run_experiment(build_config(d, "x"), sink).status == "completed"
    th = np.array([r.theta_hat for r in sink.of(TickRecord)])
    rel = theta_rel_error(th, np.array([g.theta for g in sink.of(GroundTruth)]))
    assert rel[0] > 0.5 and rel[-1] < 0.1


def test_the_stream_shapes_the_motion():
    """The first control period after a command step: the filtered, rate-limited stream
    lags the held command, so the joints move less than under the ideal hold."""
    moved = {}
    for interface in ("ideal", "libfranka"):
        d = tiny_dict()
        d["duration_s"] = 0.2
        d["robot"]["interface"] = interface
        sink = MemorySink()
        run_experiment(build_config(d, "x"), sink)
        q = np.array([r.q for r in sink.of(TickRecord)])
        moved[interface] = np.abs(q[1] - q[0]).max()
    assert 0 < moved["libfranka"] < 0.9 * moved["ideal"]
