"""Kind bundle (clhbvs/estimators/bundle.py): its forward model agrees with the Jacobian it
steps by (finite differences in every nuisance), a still model is its own fixed point, and in
the lab it learns the nuisances the lab planted."""

from __future__ import annotations

import numpy as np
import pytest

from clhbvs.estimators.bundle import N_NU, BundleState
from clhbvs.robot import tag_mount

K = np.array([[608.0, 0.0, 327.0], [0.0, 606.0, 232.0], [0.0, 0.0, 1.0]])
T_HAND_TAG, P_TAG = tag_mount(0.1, [0.0, 0.0, 0.05])
Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
R_CAM = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
D = np.c_[R_CAM, -R_CAM @ np.array([1.9, 0.05, 0.45])]


LENS = (-0.10, 0.08, 0.0005, -0.0005, 0.0)  # lab.yaml's lens


@pytest.mark.parametrize("lens", [None, LENS])
def test_the_model_moves_as_its_jacobian_says(rng, lens):
    """Central differences of BundleState.model in each of the 46 parameters (the pose's
    increments and the 40 nuisances, at ν = 0 and at a ν off zero) against its Jacobian, of
    the pinhole and of the raw pixels of a lens (k1, k2 moved by ν's)."""
    q = Q0 + rng.normal(0.0, 0.2, (4, 7))
    qd = rng.normal(0.0, 0.3, (4, 7))
    t, rows = np.array([3.0, 10.0, 40.0, 90.0]), rng.uniform(-0.5, 0.5, (4, 4))
    for nu in (np.zeros(N_NU), rng.normal(0.0, 1e-4, N_NU)):
        nu[20] = 2e-5 * np.sign(nu[20])  # a drift of 20 ppm (V δt's own change is second order)
        s = BundleState(K, D, T_HAND_TAG, P_TAG, lens)
        s.nu = nu.copy()
        pix, J = s.model(q, qd, t, rows)
        assert J.shape == (4 * 8, 6 + N_NU)
        for i in range(6 + N_NU):
            h = 1e-6
            plus, minus = (BundleState(K, D, T_HAND_TAG, P_TAG, lens) for _ in range(2))
            for st, sign in ((plus, 1.0), (minus, -1.0)):
                st.nu = nu.copy()
                delta = np.zeros(6 + N_NU)
                delta[i] = sign * h
                st.apply(delta)
            fd = (plus.model(q, qd, t, rows)[0] - minus.model(q, qd, t, rows)[0]).reshape(-1)
            fd /= 2 * h
            scale = max(np.abs(fd).max(), 1e-9)
            np.testing.assert_allclose(J[:, i], fd, atol=2e-3 * scale, err_msg=f"column {i}")


def test_the_nominal_model_is_the_pinhole_of_the_nominal_arm():
    """ν = 0: the model's pixels are π(K̂, D, the nominal corners), as kind ml's."""
    from clhbvs.arm_model import PandaKinematics
    from clhbvs.camera import project
    from clhbvs.nuisance import frames_of

    q = np.tile(Q0, (3, 1)) + np.linspace(0, 0.2, 3)[:, None]
    state = BundleState(K, D, T_HAND_TAG, P_TAG)
    pix, _ = state.model(q, np.ones((3, 7)), np.full(3, 50.0), np.zeros((3, 4)))
    X = frames_of(PandaKinematics(T_HAND_TAG), q, np.zeros((3, 7)), P_TAG).corners
    np.testing.assert_allclose(pix.reshape(-1, 2), project(K, D, X.reshape(-1, 3))[0], atol=1e-9)


def test_the_filters_prediction_is_the_bundles_model(rng):
    """What the feature filter predicts through a learnt bundle (agent.py): the corners where an
    image saw them, projected, are the model's pixels of that frame; the corners now are the
    model's at q̇ = 0 (no clock shift). At a ν off zero (lens included), per frame."""
    from clhbvs.arm_model import PandaKinematics
    from clhbvs.camera import project

    s = BundleState(K, D, T_HAND_TAG, P_TAG)
    s.nu = rng.normal(0.0, 1e-3, N_NU)
    s.nu[12], s.nu[21] = 0.004, 0.02  # a 4-ms clock offset, a 20-ms readout
    for _ in range(3):
        q, qd = Q0 + rng.normal(0.0, 0.2, 7), rng.normal(0.0, 0.3, 7)
        t, rows = 12.0, rng.uniform(-0.5, 0.5, 4)
        pix = s.model(q[None], qd[None], np.array([t]), rows[None])[0][0]
        np.testing.assert_allclose(s.project(s.corners_seen(q, qd, t, rows)), pix, atol=1e-9)
        still = s.model(q[None], np.zeros((1, 7)), np.array([t]), rows[None])[0][0]
        np.testing.assert_allclose(s.project(s.corners_now(q)), still, atol=1e-9)
        assert np.abs(still - pix).max() > 0.05  # the clock shift moved the seen corners
    s.nu[:] = 0.0  # ν = 0: the pinhole of K̂ through the nominal arm and tag
    q = Q0 + rng.normal(0.0, 0.2, 7)
    X = PandaKinematics(T_HAND_TAG).batch(q[None])
    X = X[0][0] + P_TAG @ X[1][0].T
    np.testing.assert_allclose(s.project(s.corners_now(q)), project(K, D, X)[0], atol=1e-9)
    lensed = BundleState(K, D, T_HAND_TAG, P_TAG, LENS)  # the controller's pixels of a lens
    raw = lensed.project(lensed.corners_now(q))  # ν = 0: the lab's lens estimate, undistorted
    assert np.abs(raw - project(K, D, X)[0]).max() > 0.03  # near the middle: a small bend
    np.testing.assert_allclose(
        lensed.controller_pixels(lensed.corners_now(q)), project(K, D, X)[0], atol=1e-8
    )


@pytest.mark.parametrize("option", ["ml_points=qe", "ml_d34=given"])
def test_a_bundle_without_the_corners_or_d34_is_refused(option, tmp_path):
    """Kind bundle's model is the four corners with d34 estimated: the config says so."""
    from conftest import ROOT

    from clhbvs.config_io import ConfigError, load_config

    with pytest.raises(ConfigError, match="kind bundle learns from the four corners"):
        load_config(ROOT / "configs/lab.yaml", ["estimator.kind=bundle", f"estimator.{option}"])


@pytest.mark.system
def test_in_the_lab_it_learns_what_the_lab_calibrated():
    """60 s of lab.yaml at 0.2 px with every lab effect: kind bundle's θ and d34 errors are
    below kind ml's, which trusts K̂, the nominal arm and tag and a global shutter (seed 0:
    0.148 % and 3.4 mm against 0.235 % and 4.6 mm)."""
    from conftest import ROOT, simulate

    from clhbvs.config_io import load_config
    from clhbvs.metrics import theta_rel_error
    from clhbvs.recording.records import GroundTruth, TickRecord

    out = {}
    for kind in ("ml", "bundle"):
        cfg = load_config(ROOT / "configs/lab.yaml", ["duration_s=60", f"estimator.kind={kind}"])
        sink = simulate(cfg)[1]
        tick, truth = sink.of(TickRecord)[-1], sink.of(GroundTruth)[-1]
        th = theta_rel_error(np.array([tick.theta_hat]), np.array([truth.theta]))[0]
        out[kind] = (th, abs(tick.d34_hat - truth.d34))
        assert any(e.event == "bundle_started" for e in sink.events) == (kind == "bundle")
    assert out["bundle"][0] < 0.8 * out["ml"][0], out
    assert out["bundle"][1] < 0.8 * out["ml"][1], out
