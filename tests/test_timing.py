"""The camera's timing as a lab has it: its clock off the robot's (an offset and a drift the
controller does not know) and a rolling shutter — each checked against the robot's states
recorded at every physics step, an independent record of where the arm was when."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import tiny_dict

from clhbvs.config_io import build_config
from clhbvs.options import ConfigError
from clhbvs.plant import Plant
from clhbvs.setup import build_setup


def _run(camera: dict, ticks: int = 40):
    """(readings, the true joint states after every physics step [q at step 0, 1, …]) of a
    plant driven by a varying command, stepped one physics step at a time."""
    d = tiny_dict()
    d["camera"].update(camera)
    cfg = build_config(d, "x")
    S = build_setup(cfg)
    plant = Plant(S.world, cfg.camera, cfg.robot, cfg.physics_hz, cfg.substeps, cfg.seed, 10.0)
    plant.reset()
    states = [plant.robot.joint_state()[0]]
    reads = []
    try:
        for k in range(ticks):
            reads.append(plant.sense(k / cfg.camera.fps)[0])
            plant.robot.qdot_c = np.r_[0.4 * np.sin(0.3 * k), 0.3, -0.2, 0.2, 0.1, 0.3, -0.4]
            for _ in range(cfg.substeps):
                plant.robot.step(1)
                states.append(plant.robot.joint_state()[0])
    finally:
        plant.close()
    return cfg, reads, np.array(states)


@pytest.mark.parametrize("offset_s, drift_ppm", [(0.003, 0.0), (-0.0042, 0.0), (0.001, 500.0)])
def test_a_stamp_off_by_the_clock_pairs_the_image_with_the_state_at_the_stamp(offset_s, drift_ppm):
    """The controller gets the joint state at (exposure time + offset + drift · t), linear
    between physics steps, and that stamp as t_image."""
    latency = 0.05
    cam = {"latency_s": latency, "clock_offset_s": offset_s, "clock_drift_ppm": drift_ppm}
    cfg, reads, states = _run(cam)
    hz = cfg.physics_hz
    for k, r in enumerate(reads[5:], start=5):
        t = k / cfg.camera.fps
        stamp = t - round(latency * hz) / hz + offset_s + 1e-6 * drift_ppm * t
        assert r.t_image == pytest.approx(stamp, abs=1e-12)
        i = stamp * hz  # physics steps since the start
        lo = int(np.floor(i))
        expected = states[lo] + (i - lo) * (states[lo + 1] - states[lo])
        assert np.allclose(r.q_image, expected, atol=1e-12)
        assert not np.allclose(r.q_image, states[k * cfg.substeps - round(latency * hz)])


def test_without_a_clock_error_the_stamp_is_the_exposure():
    cfg, reads, states = _run({"latency_s": 0.05})
    m = round(0.05 * cfg.physics_hz)
    for k, r in enumerate(reads[2:], start=2):
        assert np.array_equal(r.q_image, states[k * cfg.substeps - m])


@pytest.mark.parametrize(
    "camera, message",
    [
        ({"latency_s": 0.01, "clock_offset_s": 0.02}, "set camera.latency_s ≥ 0.02"),
        ({"latency_s": 0.05, "clock_offset_s": 0.045, "clock_drift_ppm": 1000.0},
         "camera.clock_offset_s: an image stamped 0.051 s late"),
        ({"latency_s": 0.05, "clock_offset_s": 0.001, "timestamps": False},
         "images without timestamps"),
        ({"latency_s": 0.005, "readout_s": 0.02}, "set latency_s ≥ 0.01"),
    ],
)  # fmt: skip
def test_timings_the_loop_cannot_have_are_refused(camera, message):
    d = tiny_dict()
    d["camera"].update(camera)
    with pytest.raises(ConfigError, match=message):
        build_config(d, "x")


def _rolling_corners(cfg, S, states, k: int, readout: float) -> np.ndarray:
    """Each corner of tick k found independently: the numpy kinematic model at the recorded
    states (linear between physics steps), the time τ at which the corner's own row is exposed
    solved by Brent's method (τ = row_time(v(τ)))."""
    from scipy.optimize import brentq

    from clhbvs.arm_model import PandaKinematics
    from clhbvs.camera import distort, project

    w, hz = S.world, cfg.physics_hz
    arm = PandaKinematics(w.T_hand_tag)
    stamp = k * cfg.substeps - round(cfg.camera.latency_s * hz)  # in physics steps

    def corner(i: int, tau: float) -> np.ndarray:
        s = stamp + tau * hz
        lo = int(np.floor(s))
        arm.reset(states[lo] + (s - lo) * (states[lo + 1] - states[lo]))
        p, R = arm.tag_pose()
        pix = project(w.K, w.D, (p + R @ w.P_tag[i])[None])[0]
        return distort(w.K, w.dist, pix)[0]

    h = cfg.camera.height_px
    out = []
    for i in range(4):

        def g(tau: float, i: int = i) -> float:
            return float((corner(i, tau)[1] / (h - 1) - 0.5) * readout - tau)

        out.append(corner(i, brentq(g, -readout, readout, xtol=1e-14)))
    return np.array(out)


def test_a_rolling_shutter_sees_each_corner_when_its_row_is_exposed():
    """Ideal camera, lens on: the corners equal the independent solution to 1e-6 px, and differ
    from the global shutter's (the pose at the stamp) by the motion over their rows' delays."""
    readout = 0.03
    cam = {"latency_s": 0.05, "readout_s": readout, "distortion": [-0.1, 0.08, 5e-4, -5e-4, 0.0]}
    d = tiny_dict()
    d["camera"].update(cam)
    cfg, reads, states = _run(cam)
    S = build_setup(cfg)
    glob_cfg, glob, _ = _run({**cam, "readout_s": 0.0})
    shifts = []
    for k in (10, 25, 39):
        expected = _rolling_corners(cfg, S, states, k, readout)
        assert np.allclose(reads[k].observation.pixels, expected, atol=1e-6)
        shifts.append(np.abs(reads[k].observation.pixels - glob[k].observation.pixels).max())
    assert 0.3 < max(shifts) < 20.0


def test_rolling_weights_interpolate_in_time_and_average_the_exposure():
    from clhbvs.cameras.rendered import rolling_weights

    taus = np.linspace(-0.02, 0.02, 5)  # 10 ms apart
    W = rolling_weights(np.array([-0.02, -0.015, 0.0, 0.0125, 0.02]), 0.0, taus)
    assert np.allclose(W.sum(axis=1), 1.0)
    assert np.allclose(W[1], [0.5, 0.5, 0, 0, 0]) and np.allclose(W[3], [0, 0, 0, 0.75, 0.25])
    assert np.allclose(W[2], [0, 0, 1, 0, 0], atol=1e-12)
    We = rolling_weights(np.array([0.0]), 0.01, taus)[0]  # a 10 ms window about τ = 0
    assert np.allclose(We.sum(), 1.0) and We[2] > 0.5 and We[1] == pytest.approx(We[3])


@pytest.mark.system
@pytest.mark.parametrize("lens", [(0.0,) * 5, (-0.1, 0.08, 5e-4, -5e-4, 0.0)])
def test_a_rendered_rolling_shutter_frame_shears_the_moving_tag(lens):
    """A tag moving fast along image x, rolling shutter of 30 ms, with and without the lab's
    lens: the detector finds the corners where rolling_truth puts them (< 0.2 px, the detector's
    accuracy), not where the stamp's pose does (> 1.5 px off: the rows' delays times the
    motion)."""
    from clhbvs.cameras import PinholeView
    from clhbvs.cameras.base import rolling_truth
    from clhbvs.cameras.rendered import SensorConfig, build

    K = np.array([[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]])
    D = np.c_[np.eye(3), np.zeros(3)]
    P_tag = np.array([[0.0, 0, 0], [0.2, 0, 0], [0.2, 0.2, 0], [0, 0.2, 0]])
    view = PinholeView(K, D, P_tag, 640, 480, lens)
    cam = build(SensorConfig(noise_std_gray=0.0), 4, 80, 0.2, view, np.random.default_rng(0), 0.03)
    R, p = np.diag([1.0, -1.0, -1.0]), np.array([-0.1, 0.1, 1.5])
    v = np.array([2.0, 0.0, 0.0])  # m/s: 810 px/s along x, ±2 px over the rows' delays

    def pose_at(dt: float):
        return p + v * dt, R

    shot = cam.observe(p, R, None, pose_at)
    expected, _ = rolling_truth(view, p, R, pose_at, 0.03)
    assert shot.observation.pixels is not None
    assert np.abs(shot.observation.pixels - expected).max() < 0.2
    assert np.abs(shot.observation.pixels - view.truth(p, R)[0]).max() > 1.5
