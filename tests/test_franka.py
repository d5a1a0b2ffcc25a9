"""The libfranka joint-velocity interface and the joint reading, each in isolation."""

import math

import numpy as np
import pytest
from conftest import simulate, tiny_dict

from clhbvs._pybullet import pb
from clhbvs.config_io import build_config
from clhbvs.franka import MAX_ACC, MAX_JERK, MAX_VEL, VelocityStream, limit_rate, lowpass
from clhbvs.metrics import theta_rel_error
from clhbvs.recording.records import GroundTruth, TickRecord
from clhbvs.recording.sink import MemorySink
from clhbvs.robot import ArmModel, JointReading, Panda, tag_mount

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


@pytest.mark.parametrize("cutoff, rate_limit", [(100.0, True), (1000.0, True), (30.0, False)])
def test_stream_is_lowpass_then_limit_rate_per_joint(cutoff, rate_limit):
    """The stream's fused loop returns exactly (==) the scalar reference functions' doubles,
    through saturated and unsaturated stretches."""
    rng = np.random.default_rng(5)
    s = VelocityStream(DT, cutoff_hz=cutoff, rate_limit=rate_limit)
    v, a = [0.0] * 7, [0.0] * 7
    for k in range(3000):
        target = rng.normal(0, 4.0 if k % 500 < 250 else 0.05, 7).tolist()
        out = list(target)
        if cutoff < 1000.0:
            out = [lowpass(DT, out[i], v[i], cutoff) for i in range(7)]
        if rate_limit:
            out = [
                limit_rate(DT, MAX_VEL[i], MAX_ACC[i], MAX_JERK[i], out[i], v[i], a[i])
                for i in range(7)
            ]
        a = [(out[i] - v[i]) / DT for i in range(7)]
        v = out
        assert s.next(target) == out


def test_stream_passes_a_feasible_command_unchanged():
    """Without the filter, a slow command is sent as it is (the limiter only clips)."""
    s = VelocityStream(DT, cutoff_hz=1000.0)
    for k in range(2000):
        target = [0.3 * math.sin(0.5 * k * DT)] * 7
        assert s.next(target) == pytest.approx(target, abs=1e-12)


def test_joint_reading_noise_and_offsets():
    from clhbvs.streams import stream

    q9 = np.r_[np.linspace(-1, 1, 7), 0.04, 0.04]
    offsets = stream("joint_offsets", 4).normal(0.0, 2e-3, 7)  # as setup.build_world draws
    r = JointReading(1e-3, offsets, stream("joint_noise", 4))
    reads = np.array([r.read(q9)[:7] - q9[:7] for _ in range(4000)])
    assert np.allclose(reads.mean(0), r.offset, atol=5e-5)  # 4σ/√4000 ≈ 6e-5
    assert np.allclose(reads.std(0), 1e-3, rtol=0.05)
    assert 1e-4 < np.abs(r.offset).max() < 1e-2  # drawn once, σ 2e-3
    assert np.array_equal(r.read(q9)[7:], q9[7:])  # the fingers are read as they are
    exact = JointReading(0.0, np.zeros(7), stream("joint_noise", 0))
    assert exact.read(q9) is q9  # exact: untouched


def test_an_arm_model_has_the_simulated_robots_kinematics_exactly(rng):
    """The controller's kinematic model (its own client, reset to a configuration) gives the
    bits the simulated robot gives at that state after physics steps: the loop may compute the
    controller's kinematics from its reading without touching the world."""
    T, _ = tag_mount(0.2, [0.07, 0.0, 0.06])
    c = pb.connect(pb.DIRECT)
    model = ArmModel(990.0, T)
    try:
        robot = Panda(c, 1 / 990, T)
        robot.reset(np.array([-0.2048, -0.8899, -0.0216, -2.3135, 0.066, 1.5088, 0.3655]))
        robot.qdot_c = rng.normal(0, 0.2, 7)
        for _ in range(5):
            robot.step(33)
            q9, _ = robot.joint_state()
            a, b = robot.kinematics(q9), model.kinematics(q9)
            for f in ("bx", "J_v", "J_w", "R_base_tag"):
                assert np.array_equal(getattr(a, f), getattr(b, f)), f
    finally:
        model.close()
        pb.disconnect(c)


@pytest.mark.system
def test_loop_with_the_panda_interface_still_learns():
    """tiny run through the libfranka stream with joint noise and offsets: completes, learns."""
    d = tiny_dict()
    d["robot"].update(interface="libfranka", joint_noise_std_rad=1e-4, joint_offset_std_rad=1e-4)
    sink = MemorySink()
    assert simulate(build_config(d, "x"), sink)[0].status == "completed"
    th = np.array([r.theta_hat for r in sink.of(TickRecord)])
    rel = theta_rel_error(th, np.array([g.theta for g in sink.of(GroundTruth)]))
    assert rel[0] > 0.5 and rel[-1] < 0.1


@pytest.mark.system
def test_the_stream_shapes_the_motion():
    """The first control period after a command step: the filtered, rate-limited stream
    lags the held command, so the joints move less than under the ideal hold."""
    moved = {}
    for interface in ("ideal", "libfranka"):
        d = tiny_dict()
        d["duration_s"] = 0.2
        d["robot"]["interface"] = interface
        sink = MemorySink()
        simulate(build_config(d, "x"), sink)[0]
        q = np.array([r.q for r in sink.of(TickRecord)])
        moved[interface] = np.abs(q[1] - q[0]).max()
    assert 0 < moved["libfranka"] < 0.9 * moved["ideal"]


def test_a_differenced_joint_velocity_is_the_readings_motion_over_a_tick():
    """robot.joint_velocity = differenced: q̇ read = (q_read(t) − q_read(t − T)) · fps, from the
    readings themselves, zero at the first tick: noise-free it is the true state's motion over
    the tick; with encoder noise σ_q its error has the std √2 σ_q · fps."""
    from clhbvs.plant import Plant
    from clhbvs.setup import build_setup

    for noise in (1e-4, 0.0):
        d = tiny_dict()
        d["robot"].update(joint_velocity="differenced", joint_noise_std_rad=noise)
        cfg = build_config(d, "x")
        S = build_setup(cfg)
        plant = Plant(S.world, cfg.camera, cfg.robot, cfg.physics_hz, cfg.substeps, cfg.seed)
        plant.reset()
        try:
            reads, trues = [], []
            for k in range(120):
                reads.append(plant.sense(k / cfg.camera.fps)[0])
                trues.append(plant.robot.joint_state()[0])
                plant.actuate(np.r_[0.3 * np.sin(0.2 * k), 0.2, -0.1, 0.1, 0.0, 0.2, -0.3])
        finally:
            plant.close()
        assert np.array_equal(reads[0].qd, np.zeros(9))
        fps = cfg.physics_hz / cfg.substeps
        assert fps == cfg.camera.fps
        for a, b in zip(reads, reads[1:]):
            assert np.array_equal(b.qd, (b.q - a.q) * fps)
        err = np.array(
            [r.qd[:7] - (b - a)[:7] * fps for r, a, b in zip(reads[1:], trues, trues[1:])]
        )
        if noise == 0.0:
            assert np.array_equal(err, np.zeros_like(err))
        else:
            assert np.std(err) == pytest.approx(np.sqrt(2) * noise * fps, rel=0.1)  # 833 draws


def test_the_joint_limit_command_is_np_clips_to_the_bit(rng):
    """limit_command's clip without np.clip equals np.clip's result, limits binding or not."""
    T, _ = tag_mount(0.2, [0.07, 0.0, 0.06])
    c = pb.connect(pb.DIRECT)
    try:
        r = Panda(c, 1 / 990, T)
        for _ in range(200):
            q = rng.uniform(r.q_lower - 0.1, r.q_upper + 0.1)
            qdot = rng.normal(0.0, 2.0, 7)
            lo = (r.q_lower + r.limit_margin - q) / 0.1
            hi = (r.q_upper - r.limit_margin - q) / 0.1
            want = np.clip(qdot, np.minimum(lo, 0.0), np.maximum(hi, 0.0))
            ratio = np.max(np.abs(want) / r.qd_max)
            want = want / ratio if ratio > 1.0 else want
            assert r.limit_command(np.r_[q, 0.0, 0.0], qdot).tobytes() == want.tobytes()
    finally:
        pb.disconnect(c)
