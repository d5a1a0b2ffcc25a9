"""Lens distortion and calibrated intrinsics."""

import cv2
import numpy as np
import pytest
from conftest import paper_dict, simulate, tiny_dict

from clhbvs.camera import distort, project, undistort
from clhbvs.config_io import build_config
from clhbvs.metrics import theta_rel_error
from clhbvs.recording.records import GroundTruth, TickRecord
from clhbvs.recording.sink import MemorySink
from clhbvs.setup import build_setup, lab_intrinsics

K = np.array([[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]])
LENS = [-0.12, 0.05, 0.001, -0.0015, -0.01]


def test_distortion_is_opencvs_and_undistortion_inverts_it(rng):
    X = np.c_[rng.uniform(-0.5, 0.5, (300, 2)), rng.uniform(1.2, 1.8, 300)]
    ideal = (X @ K.T)[:, :2] / X[:, 2:]
    ref, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, np.array(LENS))
    assert np.abs(distort(K, LENS, ideal) - ref.reshape(-1, 2)).max() < 1e-9
    assert np.abs(undistort(K, LENS, ref.reshape(-1, 2)) - ideal).max() < 1e-9
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    cv = cv2.undistortPoints(ref, K, np.array(LENS), None, None, K, crit).reshape(-1, 2)
    assert np.abs(undistort(K, LENS, ref.reshape(-1, 2)) - cv).max() < 1e-6


def test_calibrated_intrinsics_are_off_by_the_configured_sizes():
    d = paper_dict()
    d["camera"]["distortion"] = LENS
    d["calibration"].update(
        focal_error_rel=0.003, principal_point_error_px=1.5, distortion_error_rel=0.05
    )
    intr = lab_intrinsics(build_config(d, "x"))
    K_hat, dist_hat = intr.K, intr.dist
    assert abs(K_hat[0, 0] / K[0, 0] - 1) == pytest.approx(0.003)
    assert abs(K_hat[1, 1] / K[1, 1] - 1) == pytest.approx(0.003)
    assert np.hypot(*(K_hat[:2, 2] - K[:2, 2])) == pytest.approx(1.5)
    assert np.allclose(np.abs(np.array(dist_hat) / np.array(LENS) - 1), 0.05)
    d["calibration"]["seed"] = 1
    assert not np.array_equal(lab_intrinsics(build_config(d, "x")).K, K_hat)


@pytest.mark.system
def test_a_calibrated_lens_costs_nothing():
    """Distortion known exactly: the controller's undistorted pixels are the pinhole's, so a
    noise-free run learns as well as without a lens, and p_true is the pinhole projection."""
    d = tiny_dict()
    d["camera"]["distortion"] = LENS
    cfg = build_config(d, "x")
    S = build_setup(cfg)
    sink = MemorySink()
    assert simulate(cfg, sink)[0].status == "completed"
    truth = sink.of(GroundTruth)
    x = np.array([g.x_base for g in truth])
    pin, _ = project(S.world.K, S.world.D, x)
    assert np.allclose(np.array([g.p_true for g in truth])[:, :2], pin, atol=1e-9)
    rel = theta_rel_error(
        np.array([r.theta_hat for r in sink.of(TickRecord)]), np.array([g.theta for g in truth])
    )
    assert rel[-1] < 0.025  # as without a lens (0.0194, test_run)


@pytest.mark.system
def test_the_rendered_camera_forms_the_distorted_image(rng):
    """Rendered through the lens: the detector finds the corners where OpenCV's model puts them
    in the raw image (measured 0.02 px RMS), and the controller's undistorted corners are the
    pinhole projection."""
    from clhbvs.cameras import PinholeView, make_camera
    from clhbvs.frames import rotvec_to_matrix

    d = tiny_dict()
    d["camera"].update(model="rendered", distortion=LENS)
    cfg = build_config(d, "x")
    S = build_setup(cfg)
    w = S.world
    view = PinholeView(w.K, w.D, w.P_tag, 640, 480, w.dist)
    cam = make_camera(cfg.camera, w.tag_size, view, rng)
    raw_err, pin_err = [], []
    for _ in range(15):
        p = np.array([0.35, -0.15, 0.5]) + rng.uniform(-0.08, 0.08, 3)
        R = rotvec_to_matrix(rng.normal(scale=0.15, size=3)) @ S.lab.trajectory.R0
        cam.reset()
        obs = cam.observe(p, R).observation
        assert obs.pixels is not None
        X = (p + S.lab.P_tag @ R.T) @ S.world.D[:, :3].T + S.world.D[:, 3]
        ref, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), S.world.K, np.array(LENS))
        raw_err.append(obs.pixels - ref.reshape(-1, 2))
        pin, _ = project(S.world.K, S.world.D, p + S.lab.P_tag @ R.T)
        pin_err.append(S.lab.intrinsics.to_controller(obs.pixels) - pin)
    assert np.sqrt(np.mean(np.square(raw_err))) < 0.05
    assert np.sqrt(np.mean(np.square(pin_err))) < 0.06
