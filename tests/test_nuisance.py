"""The bound with nuisances unknown (clhbvs/nuisance.py): its Jacobian against finite
differences of independent projections (OpenCV's, the numpy Panda's), the Schur complement
against the full inverse, the known-nuisance limit against information.py, the prior's
limits, and joint 1's degeneracy."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from clhbvs.arm_model import PandaKinematics
from clhbvs.camera import project
from clhbvs.information import DataModel, d34_crlb, theta_crlb_rel
from clhbvs.nuisance import (
    BLOCKS,
    Frames,
    corner_jacobians,
    frames_of,
    information,
    nuisance_std,
    of_blocks,
    pixel_jacobian,
    pose_bound,
    theta_d34_bound,
    with_prior,
)
from clhbvs.robot import tag_mount

K = np.array([[608.0, 0.0, 327.0], [0.0, 606.0, 232.0], [0.0, 0.0, 1.0]])
T_HAND_TAG, P_TAG = tag_mount(0.1, [0.0, 0.0, 0.05])
Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def _camera() -> np.ndarray:
    """D of a camera 1.5 m in front of the arm's workspace, looking back at it."""
    R = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])  # optical axis −x
    centre = np.array([1.9, 0.05, 0.45])
    return np.c_[R, -R @ centre]


def _frames(rng, n: int = 40) -> tuple[np.ndarray, Frames]:
    q = Q0 + rng.normal(0.0, 0.25, (n, 7))
    qd = rng.normal(0.0, 0.3, (n, 7))
    return q, frames_of(PandaKinematics(T_HAND_TAG), q, qd, P_TAG)


def test_the_corner_jacobian_is_the_forward_kinematics_derivative():
    arm = PandaKinematics(T_HAND_TAG)
    q = np.r_[Q0, 0.0, 0.0]
    X, J = corner_jacobians(arm.kinematics(q), P_TAG)
    eps = 1e-6
    for i in range(7):
        dq = np.zeros(9)
        dq[i] = eps
        Xp = corner_jacobians(arm.kinematics(q + dq), P_TAG)[0]
        Xm = corner_jacobians(arm.kinematics(q - dq), P_TAG)[0]
        np.testing.assert_allclose(J[:, :, i], (Xp - Xm) / (2 * eps), atol=1e-9)


def test_the_batched_frames_are_the_per_configuration_kinematics(rng):
    """frames_of (PandaKinematics.batch, vectorised) = corner_jacobians of kinematics(q) one
    configuration at a time, and its velocities J q̇."""
    q = _frames(rng, 7)[0]
    qd = rng.normal(0.0, 0.3, (7, 7))
    fr = frames_of(PandaKinematics(T_HAND_TAG), q, qd, P_TAG)
    arm = PandaKinematics(T_HAND_TAG)
    for k, qk in enumerate(q):
        X, J = corner_jacobians(arm.kinematics(np.r_[qk, 0.0, 0.0]), P_TAG)
        np.testing.assert_allclose(fr.corners[k], X, rtol=0, atol=1e-14)
        np.testing.assert_allclose(fr.jacobians[k], J, rtol=0, atol=1e-14)
        np.testing.assert_allclose(fr.velocities[k], J @ qd[k], rtol=0, atol=1e-13)


def _cv_pixels(K, D, P, k1=0.0, k2=0.0, lens=(0.0,) * 5):
    rvec = cv2.Rodrigues(D[:, :3])[0]
    dist = np.array(lens, float) + [k1, k2, 0.0, 0.0, 0.0]
    return cv2.projectPoints(P.reshape(-1, 1, 3), rvec, D[:, 3], K, dist)[0].reshape(-1, 2)


LENS = (-0.10, 0.08, 0.0005, -0.0005, 0.02)  # lab.yaml's lens, with a k3


def test_with_a_lens_the_columns_are_the_derivatives_of_opencvs_raw_pixels(rng):
    """The raw-pixel Jacobian (pixel_jacobian with a lens) against central differences of
    cv2.projectPoints with that lens: the pose (a turn exp([w]×) R and a shift), f_x, f_y, c_x,
    c_y, k1, k2, and the clock (the corners moved along their velocity: the columns that go
    through ∂p/∂X_c) — each to 1e-7 of the column's size; without a lens it is the pinhole's."""
    from clhbvs.frames import rotvec_to_matrix

    D = _camera()
    fr = _frames(rng, 5)[1]
    P = fr.corners.reshape(-1, 3)
    J = pixel_jacobian(K, D, fr, ("intrinsics", "distortion", "clock"), LENS).reshape(-1, 2, 13)
    cv = lambda K_, D_, P_=P, **k: _cv_pixels(K_, D_, P_, lens=LENS, **k)  # noqa: E731
    expected, h = {}, 1e-7
    for i in range(6):
        step = np.zeros(6)
        step[i] = h
        moved = []
        for sgn in (1.0, -1.0):
            R = rotvec_to_matrix(sgn * step[:3]) @ D[:, :3]
            moved.append(cv(K, np.c_[R, D[:, 3] + sgn * step[3:]]))
        expected[i] = (moved[0] - moved[1]) / (2 * h)
    for j, (r, c) in enumerate([(0, 0), (1, 1), (0, 2), (1, 2)]):
        Kp, Km = K.copy(), K.copy()
        Kp[r, c] += 1e-4
        Km[r, c] -= 1e-4
        expected[6 + j] = (cv(Kp, D) - cv(Km, D)) / 2e-4
    expected[10] = (cv(K, D, k1=1e-4) - cv(K, D, k1=-1e-4)) / 2e-4  # p is linear in k1, k2
    expected[11] = (cv(K, D, k2=1e-4) - cv(K, D, k2=-1e-4)) / 2e-4
    V = fr.velocities.reshape(-1, 3)
    expected[12] = (cv(K, D, P + 1e-6 * V) - cv(K, D, P - 1e-6 * V)) / 2e-6
    for col, want in expected.items():
        scale = np.abs(want).max()
        np.testing.assert_allclose(J[..., col], want, atol=1e-7 * scale, err_msg=f"column {col}")
    pinhole = pixel_jacobian(K, D, fr, ("intrinsics",))[:, 6].reshape(-1, 2)
    assert np.abs(J[..., 6] - pinhole).max() > 1e-3  # ∂p/∂f_x = x_d, not x_n
    np.testing.assert_array_equal(
        pixel_jacobian(K, D, fr, ("clock",), (0.0,) * 5), pixel_jacobian(K, D, fr, ("clock",))
    )


def test_the_nuisance_columns_are_the_derivatives_of_an_independent_projection(rng):
    """Intrinsics and k1, k2 against central differences of cv2.projectPoints; the joints'
    against the numpy Panda moved by each offset; the clock's against the corners moved along
    their velocity; the mount's and the size's against robot.tag_mount's plate shifted, turned
    and grown — each to 1e-5 of the column's size."""
    D = _camera()
    q, fr = _frames(rng, 5)
    J = pixel_jacobian(K, D, fr, tuple(BLOCKS)[:6]).reshape(5, 4, 2, -1)  # not drift, readout
    P = fr.corners
    cols = {}
    for j, (r, c) in enumerate([(0, 0), (1, 1), (0, 2), (1, 2)]):  # f_x, f_y, c_x, c_y
        h = 1e-4
        Kp, Km = K.copy(), K.copy()
        Kp[r, c] += h
        Km[r, c] -= h
        cols[6 + j] = (_cv_pixels(Kp, D, P) - _cv_pixels(Km, D, P)) / (2 * h)
    h = 1e-6
    cols[10] = (_cv_pixels(K, D, P, k1=h) - _cv_pixels(K, D, P, k1=-h)) / (2 * h)
    cols[11] = (_cv_pixels(K, D, P, k2=h) - _cv_pixels(K, D, P, k2=-h)) / (2 * h)
    arm, eps = PandaKinematics(T_HAND_TAG), 1e-6
    for j in range(6):  # joints 2–7
        dq = np.zeros(9)
        dq[j + 1] = eps
        moved = [
            [corner_jacobians(arm.kinematics(np.r_[qk, 0, 0] + s * dq), P_TAG)[0] for qk in q]
            for s in (1.0, -1.0)
        ]
        pix = [project(K, D, np.array(m).reshape(-1, 3))[0] for m in moved]
        cols[12 + j] = (pix[0] - pix[1]) / (2 * eps)
    h = 1e-6
    V = fr.velocities.reshape(-1, 3)
    Pf = P.reshape(-1, 3)
    cols[18] = (project(K, D, Pf + h * V)[0] - project(K, D, Pf - h * V)[0]) / (2 * h)
    T0 = T_HAND_TAG
    for j in range(7):  # the mount's shift (hand frame) and turn (tag frame here), the size
        moved = []
        for sgn in (1.0, -1.0):
            shift, turn, size = np.zeros(3), np.zeros(3), 0.1
            if j < 3:
                shift[j] = sgn * eps
            elif j < 6:
                turn[j - 3] = sgn * eps
            else:
                size += sgn * eps
            centre = T0[:3, 3] - T0[:3, :3] @ np.array([-0.05, -0.05, 0.0])
            T, P = tag_mount(size, centre + shift, turn)
            arm_j = PandaKinematics(T)
            X = [corner_jacobians(arm_j.kinematics(np.r_[qk, 0, 0]), P)[0] for qk in q]
            moved.append(project(K, D, np.array(X).reshape(-1, 3))[0])
        cols[19 + j] = (moved[0] - moved[1]) / (2 * eps)
    R_ht = T0[:3, :3]  # a turn φ_t in the tag frame is R_ht φ_t in the hand frame
    turn_cols = J[..., 22:25].reshape(-1, 2, 3) @ R_ht
    for i in range(3):
        np.testing.assert_allclose(
            turn_cols[:, :, i], cols.pop(22 + i), atol=1e-5 * np.abs(turn_cols).max()
        )
    assert J.shape[-1] == 26
    for col, expected in cols.items():
        got = J[..., col].reshape(-1, 2)
        scale = np.abs(expected).max()
        np.testing.assert_allclose(got, expected, atol=1e-5 * scale, err_msg=f"column {col}")


def test_the_link_columns_are_the_derivatives_of_the_arm_as_built(rng):
    """The 18 link columns (the origins of joints 2–7 moved in their parents' frames) against
    central differences of the projected corners of the numpy Panda built with each error."""
    from clhbvs.urdf import N_LINKS

    D = _camera()
    q, fr = _frames(rng, 4)
    J = pixel_jacobian(K, D, fr, ("links",)).reshape(4, 4, 2, -1)
    assert J.shape[-1] == 6 + 18
    h = 1e-6
    for col in range(18):
        i, a = 1 + col // 3, col % 3  # joint origins 2–7 (index 1–6), axis a
        pix = []
        for sgn in (1.0, -1.0):
            e = np.zeros((N_LINKS, 3))
            e[i, a] = sgn * h
            arm = PandaKinematics(T_HAND_TAG, e)
            X = np.array([corner_jacobians(arm.kinematics(np.r_[qk, 0, 0]), P_TAG)[0] for qk in q])
            pix.append(project(K, D, X.reshape(-1, 3))[0])
        expected = (pix[0] - pix[1]) / (2 * h)
        got = J[..., 6 + col].reshape(-1, 2)
        np.testing.assert_allclose(
            got, expected, atol=1e-5 * np.abs(expected).max(), err_msg=str(col)
        )


def test_without_nuisances_it_is_the_rigid_bound_of_the_four_corners(rng):
    D = _camera()
    _, fr = _frames(rng)
    P = fr.corners.reshape(-1, 3)
    th, d34 = theta_d34_bound(pose_bound(K, D, fr, 0.3), D)
    data = DataModel("tag", "all", "rigid", False)
    assert th == pytest.approx(theta_crlb_rel(K, D, P, 0.3, data), rel=1e-10)
    assert d34 == pytest.approx(d34_crlb(K, D, P, 0.3, data), rel=1e-10)


def test_the_schur_complement_is_the_pose_block_of_the_full_inverse(rng):
    D = _camera()
    _, fr = _frames(rng)
    nu = ("intrinsics", "distortion", "joints", "clock")
    J = pixel_jacobian(K, D, fr, nu)
    full = np.linalg.inv(J.T @ J / 0.3**2)[:6, :6]
    np.testing.assert_allclose(pose_bound(K, D, fr, 0.3, nu), full, rtol=1e-6)


def test_a_nuisances_marginal_is_the_inverse_of_the_pose_eliminated_information(rng):
    """nuisance_std against the other Schur complement (the pose eliminated), with a prior on
    some blocks and one parameter known (std 0: its bound is 0, the others as without it)."""
    D = _camera()
    _, fr = _frames(rng)
    nu = ("intrinsics", "distortion", "joints", "clock")
    prior = {"intrinsics": np.array([2.0, 2.0, 1.0, 0.0]), "joints": np.full(6, 2e-4)}
    J = pixel_jacobian(K, D, fr, nu)
    std = np.r_[np.full(6, np.inf), 2.0, 2.0, 1.0, 0.0, np.inf, np.inf, np.full(6, 2e-4), np.inf]
    keep = std > 0
    F = (J.T @ J / 0.3**2)[np.ix_(keep, keep)] + np.diag(1.0 / std[keep] ** 2)
    S = F[6:, 6:] - F[6:, :6] @ np.linalg.inv(F[:6, :6]) @ F[:6, 6:]
    expect = np.sqrt(np.diag(np.linalg.inv(S)))
    got = nuisance_std(K, D, fr, 0.3, nu, prior)
    assert got[3] == 0.0 and len(got) == 13
    np.testing.assert_allclose(np.delete(got, 3), expect, rtol=1e-7)
    assert got[0] < 2.0 and got[7] < 2e-4  # the data add to the prior


def test_a_subset_of_the_blocks_is_the_information_computed_with_that_subset(rng):
    """of_blocks: the rows and columns of (w, t, some blocks) taken from the information over
    every block are the information computed with those blocks alone (with their prior)."""
    _, fr = _frames(rng)
    D, every = _camera(), ("intrinsics", "distortion", "joints", "clock", "mount", "tag_size")
    J = pixel_jacobian(K, D, fr, every)
    F_all = J.T @ J / 0.3**2
    prior = {"intrinsics": np.full(4, 2.0), "joints": np.zeros(6), "mount": np.full(6, 1e-3)}
    for subset in ((), ("joints",), ("clock", "mount"), ("intrinsics", "joints", "tag_size")):
        direct, keep = information(K, D, fr, 0.3, subset, prior)
        taken, keep2 = with_prior(of_blocks(F_all, every, subset), subset, prior)
        np.testing.assert_array_equal(keep, keep2)
        np.testing.assert_allclose(taken, direct, rtol=1e-12, atol=1e-12 * np.abs(direct).max())


def test_a_prior_lies_between_known_and_unknown(rng):
    """std 0: the nuisances are known (the plain bound); ∞: no prior (the Schur bound); a
    finite spread in between, and the narrower the spread the nearer the known bound."""
    D = _camera()
    _, fr = _frames(rng)
    nu = ("intrinsics", "distortion", "joints")

    def bound(std):
        prior = None if std is None else {n: np.full(BLOCKS[n], std) for n in nu}
        return theta_d34_bound(pose_bound(K, D, fr, 0.3, nu, prior), D)

    known = theta_d34_bound(pose_bound(K, D, fr, 0.3), D)
    assert bound(0.0) == pytest.approx(known, rel=1e-12)
    assert bound(np.inf) == pytest.approx(bound(None), rel=1e-12)
    wide, narrow = bound(1e-2), bound(1e-4)
    for i in range(2):
        assert known[i] < narrow[i] < wide[i] < bound(None)[i]


def test_joint_one_offset_is_a_turn_of_the_camera_about_the_base_axis(rng):
    """Why the joints block starts at joint 2: joint 1's pixel column lies in the span of the
    pose's columns (least-squares residual ~1e-12 of its size), so no data separate it from D;
    joint 2's does not."""
    D = _camera()
    _, fr = _frames(rng)
    pose = pixel_jacobian(K, D, fr, ())
    for joint, expect_in_span in ((0, True), (1, False)):
        one = Frames(fr.corners, fr.jacobians[..., [joint] * 7], fr.velocities)
        col = pixel_jacobian(K, D, one, ("joints",))[:, 6]
        coef = np.linalg.lstsq(pose, col, rcond=None)[0]
        residual = np.linalg.norm(pose @ coef - col) / np.linalg.norm(col)
        assert (residual < 1e-9) == expect_in_span, (joint, residual)


def test_an_unknown_block_is_refused():
    D = _camera()
    fr = Frames(np.zeros((1, 4, 3)) + [0.3, 0.0, 0.4], np.zeros((1, 4, 3, 7)), np.zeros((1, 4, 3)))
    with pytest.raises(ValueError, match="nuisance 'focus': not one of intrinsics"):
        pixel_jacobian(K, D, fr, ("focus",))


@pytest.mark.system
def test_a_run_reports_the_nuisance_bounds_beside_the_known_one(tmp_path, monkeypatch):
    """A 6-s run of kind ml at 0.5 px: its metrics carry the four-corner bound with nothing
    unknown (= theta_crlb_rel: the same data, the nominal arm is the true one here), the
    Schur bound with K, k1 k2, joints 2–7 and the clock unknown, and the Bayesian one with the
    lab's stated spreads (here K and the joints calibrated: only the clock left unknown)."""
    from conftest import tiny_dict

    from clhbvs import bound_metrics
    from clhbvs.bound_metrics import bound_inputs
    from clhbvs.config_io import build_config
    from clhbvs.metrics import compute_metrics, theta_ref_from_setup
    from clhbvs.recording import topics
    from clhbvs.recording.mcap_log import read_log, read_metadata
    from clhbvs.runner import run_to_dir
    from clhbvs.setup import build_setup

    d = tiny_dict(kind="ml", ml_d34="estimate", d34="reference")
    d["camera"]["pixel_noise_std_px"] = 0.5
    cfg = build_config(d, "tiny")
    run_dir, m = run_to_dir(cfg, build_setup(cfg), tmp_path, rerun=False)
    # the metrics decode only the log's LOGGED_FIELDS: the same as from every field
    log_path, meta = run_dir / "log.mcap", read_metadata(run_dir / "log.mcap")
    theta_ref = theta_ref_from_setup(meta["setup"])
    full = compute_metrics(read_log(log_path), theta_ref, bound_inputs(meta["setup"], cfg))
    assert {k: m[k] for k in full} == full
    # the nuisance bound's data summed over blocks of 37 ticks: the run's data in one
    log = read_log(log_path)
    tick, gt = log[topics.TICK], log[topics.GROUND_TRUTH]
    seen, b = tick["target_visible"] > 0.5, bound_inputs(meta["setup"], cfg)
    monkeypatch.setattr(bound_metrics, "CHUNK_TICKS", 37)
    assert len(seen) > 4 * 37
    blocks = bound_metrics.nuisance_metrics(tick, gt, seen, b)
    monkeypatch.setattr(bound_metrics, "CHUNK_TICKS", len(seen))
    whole = bound_metrics.nuisance_metrics(tick, gt, seen, b)
    for key, value in whole.items():  # without a prior the Schur complement is ill-conditioned:
        rel = 1e-6 if "_nuisance" in key and "prior" not in key else 1e-11  # rounding × 1e8
        assert blocks[key] == pytest.approx(value, rel=rel), key
    assert m["theta_crlb_rel_corners"] == pytest.approx(m["theta_crlb_rel"], rel=1e-9)
    assert m["d34_crlb_corners_m"] == pytest.approx(m["d34_crlb_m"], rel=1e-9)
    for name in ("theta_crlb_rel", "d34_crlb"):
        unit = "_m" if name == "d34_crlb" else ""
        known, prior, none = (
            m[f"{name}_{x}{unit}"] for x in ("corners", "nuisance_prior", "nuisance")
        )
        assert known < prior < none, (name, known, prior, none)
    clock_only = m["theta_crlb_rel_nuisance_prior"] / m["theta_crlb_rel_corners"]
    assert clock_only < 1.05  # the clock alone costs 1 % here; everything unknown 7×
    assert m["theta_crlb_rel_nuisance"] / m["theta_crlb_rel_corners"] > 5.0
    # python -m clhbvs.report.bounds: the same bounds, by row, at the run's measured noise
    from clhbvs.report.bounds import nuisance_table

    rows = nuisance_table(str(run_dir), m["pixel_noise_std_measured"])[2:]
    assert [r.split("  ")[1].strip() for r in rows][0] == "nothing" and len(rows) == 9
    first, last = rows[0].split(), rows[-1].split()
    assert float(first[1]) == pytest.approx(100 * m["theta_crlb_rel_corners"], abs=6e-5)
    assert float(last[-8]) == pytest.approx(100 * m["theta_crlb_rel_nuisance"], abs=6e-5)
    assert float(last[-2]) == pytest.approx(1e3 * m["d34_crlb_nuisance_prior_m"], abs=6e-4)


def test_the_bound_counts_the_drift_readout_and_links_where_the_lab_has_them():
    """bound_inputs: lab.yaml's camera drifts (20 ppm) and has a rolling shutter (20 ms), its
    arm has link errors (0.2 mm), so all are unknowns of its nuisance bound (the links with
    their spread as prior); paper.yaml has none of them."""
    import json

    from conftest import ROOT

    from clhbvs.bound_metrics import NUISANCES, bound_inputs
    from clhbvs.config_io import load_config

    for name, extra in (("lab", ("drift", "readout", "links")), ("paper", ())):
        cfg = load_config(ROOT / "configs" / f"{name}.yaml", [])
        b = bound_inputs({"K": json.dumps(cfg.camera.K)}, cfg)
        assert b is not None and b.nuisances == NUISANCES + extra, name
        assert b.height_px == cfg.camera.height_px
        assert np.all(b.prior_std["links"] == cfg.robot.link_error_std_m)
    cfg = load_config(ROOT / "configs/lab.yaml", ["camera.readout_s=0.0"])
    assert bound_inputs({"K": json.dumps(cfg.camera.K)}, cfg).nuisances[-2:] == ("drift", "links")


def test_kind_bundles_bound_counts_the_priors_it_uses():
    """bound_inputs of a kind-bundle config: the priors are the kind's own (bundle_prior_*,
    the clock's, drift's and readout's too, which the lab states none of), each block the
    size nuisance.py gives it; kind ml's are the lab's stated spreads, none on the clock."""
    import json

    from conftest import ROOT

    from clhbvs.bound_metrics import bound_inputs
    from clhbvs.config_io import load_config

    sets = ["estimator.kind=bundle", "estimator.bundle_prior_drift_ppm=7.0"]
    cfg = load_config(ROOT / "configs/lab.yaml", sets)
    b = bound_inputs({"K": json.dumps(cfg.camera.K)}, cfg)
    e = cfg.estimator
    assert {k: len(v) for k, v in b.prior_std.items()} == {n: BLOCKS[n] for n in b.prior_std}
    assert b.prior_std["drift"][0] == pytest.approx(7e-6, rel=1e-12)
    assert b.prior_std["clock"][0] == e.bundle_prior_clock_s
    assert b.prior_std["readout"][0] == e.bundle_prior_readout_s
    assert np.all(b.prior_std["links"] == e.bundle_prior_link_m)
    ml = load_config(ROOT / "configs/lab.yaml", ["estimator.kind=ml"])
    b = bound_inputs({"K": json.dumps(ml.camera.K)}, ml)
    assert "clock" not in b.prior_std and "drift" not in b.prior_std
    assert np.all(b.prior_std["joints"] == ml.robot.joint_offset_std_rad)
