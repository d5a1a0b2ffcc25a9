"""The excitation design's nuisance bound (design.predicted_nuisance_bound): frames of planned
poses against the arm's own frames, and the camera's frame rate against the design's samples
(the prior's information is not scaled with them)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from conftest import PAPER, paper_dict
from typer.testing import CliRunner

from clhbvs.arm_model import PandaKinematics
from clhbvs.bound_metrics import BoundInputs
from clhbvs.camera import project
from clhbvs.cli import app
from clhbvs.design import SAMPLE_HZ, predicted_nuisance_bound
from clhbvs.information import DataModel
from clhbvs.nuisance import frames_of, pose_bound, pose_frames, sensor_rows, theta_d34_bound
from clhbvs.robot import tag_mount

T_HAND_TAG, P_TAG = tag_mount(0.1, [0.0, 0.0, 0.05])
Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def test_frames_of_planned_poses_are_the_arms_frames(rng):
    """The same poses and velocities (v = J_v q̇, ω = J_ω q̇ of the numpy arm): pose_frames'
    corners, corner velocities (v + ω × r), mount and size blocks are frames_of's."""
    arm = PandaKinematics(T_HAND_TAG)
    q = Q0 + rng.normal(0.0, 0.2, (12, 7))
    qd = rng.normal(0.0, 0.3, (12, 7))
    p, R, J_v, J_w = arm.batch(q)
    v, w = np.einsum("nij,nj->ni", J_v, qd), np.einsum("nij,nj->ni", J_w, qd)
    a = frames_of(arm, q, qd, P_TAG)
    b = pose_frames(p, R, v, w, P_TAG, T_HAND_TAG, np.arange(12) / 10.0)
    for name in ("corners", "velocities", "mount", "tag_size"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=1e-12, err_msg=name)
    assert np.isnan(b.jacobians).all()  # no arm: the joints' block is not for these frames


def test_the_prediction_at_the_designs_rate_is_the_bound_at_the_cameras():
    """Samples at SAMPLE_HZ with σ/√(fps/SAMPLE_HZ) predict the bound of the camera's own
    frames at σ (a smooth path: within 1 %), the priors unscaled; scaling the prior's
    information with the data's would move d34's by more than 5 %."""
    from clhbvs.config_io import build_config
    from clhbvs.setup import build_setup

    cfg = build_config(paper_dict(), "design-nuisance")
    lab = build_setup(cfg).lab
    K = lab.K
    prior = {
        "intrinsics": np.array([1.8, 1.8, 1.06, 1.06]),
        "distortion": np.array([0.005, 0.004]),
        "mount": np.r_[np.full(3, 5e-4), np.full(3, np.deg2rad(0.3))],
        "tag_size": np.array([2e-4]),
    }
    nus = ("intrinsics", "distortion", "clock", "mount", "tag_size", "drift", "readout")
    bound = BoundInputs(K, DataModel("tag", "all", "rigid", False), lab.T_hand_tag, lab.P_tag,
                        prior, nus, 480)  # fmt: skip
    at = lambda hz: [lab.trajectory.sample(float(t)) for t in np.arange(0.0, 100.0, 1.0 / hz)]  # noqa: E731
    predicted = predicted_nuisance_bound(lab, at(SAMPLE_HZ), 30.0, bound, 0.2)
    s = at(30.0)
    p, R = np.array([x.p for x in s]), np.array([x.R for x in s])
    v, w = np.array([x.v for x in s]), np.array([x.w for x in s])
    fr = pose_frames(p, R, v, w, lab.P_tag, lab.T_hand_tag, np.arange(len(s)) / 30.0)
    pix = project(K, lab.D_ref, fr.corners.reshape(-1, 3))[0].reshape(len(s), -1, 2)
    fr = replace(fr, rows=sensor_rows(pix[..., 1], 480))
    direct = theta_d34_bound(pose_bound(K, lab.D_ref, fr, 0.2, nus, prior), lab.D_ref)
    np.testing.assert_allclose(predicted, direct, rtol=0.01)
    # the wrong scaling: the prior's information × fps/SAMPLE_HZ with the data's
    tight = {k: v / np.sqrt(30.0 / SAMPLE_HZ) for k, v in prior.items()}
    wrong = predicted_nuisance_bound(lab, at(SAMPLE_HZ), 30.0, replace(bound, prior_std=tight), 0.2)
    assert abs(wrong[1] / direct[1] - 1.0) > 0.05


def test_design_refuses_an_unknown_bound(tmp_path):
    out = tmp_path / "d.yaml"
    res = CliRunner().invoke(app, ["design", str(PAPER), "--out", str(out), "--bound", "all"])
    assert res.exit_code == 2 and "--bound 'all': not known or nuisance" in res.output
    assert not out.exists()
