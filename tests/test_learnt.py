"""What an estimator learnt beyond D against the world's truth (clhbvs/learnt.py): the true ν
through kind bundle's model is the world, and a lab run's record and metrics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from clhbvs.learnt import LABELS, true_nuisances

K_HAT = np.array([[610.0, 0.0, 320.0], [0.0, 609.0, 240.0], [0.0, 0.0, 1.0]])
K_TRUE = np.array([[612.1, 0.0, 321.3], [0.0, 607.4, 238.9], [0.0, 0.0, 1.0]])


def test_the_true_nu_put_in_the_bundles_model_is_the_world():
    """ν = true_nuisances: kind bundle's model (its K, its corners at the encoders' reading)
    is the true camera and the true arm — the signs of δK and δq are the model's — and its raw
    pixels are the true lens's exactly: for a lab that does not undistort (lens estimate 0) and
    for one whose lens estimate is off in k1 and k2 (the model is of raw pixels)."""
    from clhbvs.arm_model import PandaKinematics
    from clhbvs.camera import distort, project
    from clhbvs.estimators.bundle import NUISANCES, BundleState
    from clhbvs.robot import tag_mount

    T, P = tag_mount(0.1, [0.0, 0.0, 0.05])
    R = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    D = np.c_[R, -R @ np.array([1.9, 0.05, 0.45])]
    # joint 1's offset is no nuisance (a turn of D about {B}'s z: nuisance.py), so 0 here
    offsets = np.array([0.0, -2e-4, 1e-4, 2.5e-4, -1e-4, 3e-4, -2e-4])
    lens = [-0.1, 0.08, 0.0005, -0.0005, 0.0]
    for lens_hat in ([0.0] * 5, [-0.105, 0.076, 0.0005, -0.0005, 0.0]):
        record = {
            "blocks": json.dumps(list(NUISANCES)),
            "K_true": json.dumps(K_TRUE.tolist()),
            "dist_true": json.dumps(lens if any(lens_hat) else lens[:2] + [0.0] * 3),
            "dist_hat": json.dumps(lens_hat),
            "joint_offsets_true": json.dumps(offsets.tolist()),
        }
        nu = true_nuisances(record, K_HAT)
        assert np.isnan(nu[12:]).all() and not np.isnan(nu[:12]).any()
        state = BundleState(K_HAT, D, T, P, lens_hat)
        state.nu = np.nan_to_num(nu)
        np.testing.assert_allclose(state.K, K_TRUE, atol=1e-12)
        q_true = np.array([0.1, -0.3, 0.05, -2.2, 0.1, 2.0, 0.8])
        q_read = q_true + offsets  # the encoders' reading (robot.JointReading)
        p_e, R_tag = PandaKinematics(T).batch(q_true[None])[:2]
        X = state.corners_now(q_read)
        np.testing.assert_allclose(X, p_e[0] + P @ R_tag[0].T, atol=1e-12)
        assert np.abs(state.corners_now(q_true) - X).max() > 1e-5  # the offsets matter
        raw = distort(K_TRUE, json.loads(record["dist_true"]), project(K_TRUE, D, X)[0])
        np.testing.assert_allclose(state.project(X), raw, atol=1e-9)
    assert sum(len(v) for v in LABELS.values()) == 12


@pytest.mark.system
def test_a_bundle_run_logs_what_it_learnt_and_metrics_set_it_against_the_bound(tmp_path):
    """12 s of lab.yaml with kind bundle: the log's ``learnt`` record holds the final ν̂ and the
    world's values; the joints' true ν is minus the world's encoder offsets (setup's World),
    the errors are ν̂ − ν, the bound's marginals lie below the lab's prior spreads (the data add
    to them) and the ratios are the errors over them. Kind ml's log has no such record."""
    from conftest import ROOT

    from clhbvs.config_io import load_config
    from clhbvs.recording.mcap_log import read_metadata
    from clhbvs.runner import run_to_dir
    from clhbvs.setup import build_setup

    for kind in ("bundle", "ml"):
        cfg = load_config(ROOT / "configs/lab.yaml", ["duration_s=12", f"estimator.kind={kind}"])
        setup = build_setup(cfg)
        run_dir, m = run_to_dir(cfg, setup, tmp_path / kind, rerun=False)
        meta = read_metadata(run_dir / "log.mcap")
        if kind == "ml":
            assert "learnt" not in meta and "nuisance_error" not in m
            continue
        rec = meta["learnt"]
        nu_hat = np.array(json.loads(rec["estimate"]))
        assert len(nu_hat) == 40 and json.loads(rec["blocks"])[:3] == [
            "intrinsics",
            "distortion",
            "joints",
        ]
        offsets = setup.world.joint_offsets
        assert np.allclose(offsets, json.loads(rec["joint_offsets_true"]), rtol=0, atol=0)
        err, std, ratio = (
            m["nuisance_error"],
            m["nuisance_bound_std"],
            m["nuisance_error_over_bound"],
        )
        for j in range(2, 8):
            assert err[f"q{j}"] == pytest.approx(nu_hat[6 + j - 2] + offsets[j - 1], abs=1e-15)
            assert 0 < std[f"q{j}"] < cfg.robot.joint_offset_std_rad
        assert 0 < std["f_x"] < cfg.calibration.focal_error_rel * cfg.camera.K[0][0]
        for name in err:
            assert ratio[name] == pytest.approx(err[name] / std[name], rel=1e-12)
