"""The Fisher information and Cramér–Rao bound against finite differences; the maximum-
likelihood pose reaches the bound; estimator kind ml is exact without noise and efficient with."""

import numpy as np
import pytest
from conftest import estimator
from test_estimator import D34, P_TAG, THETA, D, K, tag_samples

from clhbvs.bound_metrics import BoundInputs, information_metrics
from clhbvs.camera import D_from_theta, project
from clhbvs.estimators import TagCorners
from clhbvs.estimators.ml import PoseFit, rigid_from_dlt
from clhbvs.frames import rotvec_to_matrix
from clhbvs.information import (
    PAPER_DATA,
    DataModel,
    fisher_information,
    jacobian_dlt,
    jacobian_rigid,
    theta_crlb_rel,
    theta_jacobian_rigid,
)
from clhbvs.robot import tag_mount


def points(rng, n):
    return rng.uniform([0.2, -0.3, 0.35], [0.5, 0.1, 0.65], size=(n, 3))


def rigid_D(phi):
    """D = [exp([w]×) R, t + δt] for φ = (w, δt) (6,), about the test camera D."""
    return np.hstack([rotvec_to_matrix(phi[:3]) @ D[:, :3], (D[:, 3] + phi[3:])[:, None]])


def numeric_jacobian(f, x, h=1e-7):
    cols = [(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(len(x))]
    return np.stack(cols, axis=-1)


def test_jacobians_match_finite_differences(rng):
    P = points(rng, 7)
    num = numeric_jacobian(lambda th: project(K, D_from_theta(th, D34), P)[0], THETA)
    assert np.allclose(jacobian_dlt(K, D, P), num, rtol=1e-6, atol=1e-4)
    num = numeric_jacobian(lambda phi: project(K, rigid_D(phi), P)[0], np.zeros(6))
    assert np.allclose(jacobian_rigid(K, D, P), num, rtol=1e-6, atol=1e-4)
    num = numeric_jacobian(lambda phi: rigid_D(phi).reshape(-1)[:11], np.zeros(6))
    assert np.allclose(theta_jacobian_rigid(D), num, atol=1e-8)


def test_bound_from_finite_difference_fisher(rng):
    """theta_crlb_rel = √trace(F⁻¹)/‖θ‖ with F from finite differences of the projection."""
    P, sigma = points(rng, 60), 0.7
    J = numeric_jacobian(lambda th: project(K, D_from_theta(th, D34), P)[0], THETA)
    F = np.einsum("nij,nik->jk", J, J) / sigma**2
    assert np.allclose(fisher_information(K, D, P, sigma, "dlt"), F, rtol=1e-6)
    expect = np.sqrt(np.trace(np.linalg.inv(F))) / np.linalg.norm(THETA)
    bound = theta_crlb_rel(K, D, P, sigma, PAPER_DATA)
    assert bound == pytest.approx(expect, rel=1e-5)
    # the bound scales with σ, and the rigid model (6 parameters) is tighter than the DLT (11)
    assert theta_crlb_rel(K, D, P, 2 * sigma, PAPER_DATA) == pytest.approx(2 * bound, rel=1e-9)
    assert theta_crlb_rel(K, D, P, sigma, DataModel(model="rigid")) < expect / 5


def test_rigid_from_dlt_recovers_a_scaled_pose():
    assert np.allclose(rigid_from_dlt(-2.5 * D), D, atol=1e-12)


def test_pose_fit_is_efficient(rng):
    """The ML pose over 100 noise draws: RMS error within 15 % of the Cramér–Rao bound
    (the RMS of 100 draws has ≈ 5 % sampling error), for d34 estimated and given."""
    P = points(rng, 40)
    pix0, _ = project(K, D, P)
    for d34 in (None, D34):
        errs = []
        for _ in range(100):
            fit = PoseFit(K, d34)
            fit.add(pix0 + rng.normal(0, 1.0, pix0.shape), P)
            fit.start(rigid_D(np.array([0.02, -0.01, 0.01, 0.03, -0.02, 0.01])))
            fit.iterate(15)
            errs.append(fit.D.reshape(-1)[:11] - THETA)
        rms = np.sqrt(np.mean(np.sum(np.square(errs), axis=1))) / np.linalg.norm(THETA)
        bound = theta_crlb_rel(K, D, P, 1.0, DataModel("qe", "all", "rigid", d34 is not None))
        assert 0.85 < rms / bound < 1.15, (d34, rms / bound)
        assert fit.sigma_hat == pytest.approx(1.0, rel=0.2)


def test_ml_kind_is_exact_without_noise(rng):
    est = estimator("ml", THETA * 1.3 + 0.05, D34 * 1.02, t_e_s=5.0, tau_d_s=5.0, gamma=0.4)
    for t, data in tag_samples(rng, 600):
        est.step(t, data)
    assert np.linalg.norm(est.theta_hat - THETA) / np.linalg.norm(THETA) < 1e-6
    assert est.d34 == pytest.approx(D34, rel=1e-9)  # estimated, though the prior was 2 % off
    assert [e[1] for e in est.events] == ["ml_started", "learning_window_frozen"]


def test_ml_kind_within_the_bound_where_the_raw_law_is_not(rng):
    """At 2 px, 5 draws of 300 samples: kind ml's RMS error is within 1.5× its CRLB; the
    paper's raw law (no regressor filter) on the same samples misses 2× the bound of its own,
    poorer data (errors in variables). Measured with the fixture's seed: 1.03 and 2.46."""
    rel = lambda th: np.linalg.norm(th - THETA) / np.linalg.norm(THETA)  # noqa: E731
    ratios = []
    for _ in range(5):
        data = list(tag_samples(rng, 300, noise=2.0))
        ml = estimator("ml", THETA * 1.2, D34, t_e_s=5.0, tau_d_s=5.0)
        raw = estimator("composite", THETA * 1.2, D34, t_e_s=5.0, tau_d_s=5.0)
        for t, items in data:
            ml.step(t, items)
            raw.step(t, items)
        points = [items[TagCorners].points_base for _, items in data]
        corners = np.concatenate(points)
        ml_bound = theta_crlb_rel(K, D, corners, 2.0, DataModel("tag", "all", "rigid", False))
        learning = np.array([p[0] for p in points[:150]])  # Q_e before T_e = 5 s
        raw_bound = theta_crlb_rel(K, D, learning, 2.0, PAPER_DATA)
        ratios.append((rel(ml.theta_hat) / ml_bound, rel(raw.theta_hat) / raw_bound))
    ml_ratio, raw_ratio = np.sqrt(np.mean(np.square(ratios), axis=0))
    assert ml_ratio < 1.5, ratios
    assert raw_ratio > 2.0, ratios


def test_information_metrics_of_a_log(rng):
    """From a hand-made log: σ measured from p − p_true, the bound over the ticks each data
    model uses (the learning window: before the freeze), and the efficiency."""
    n, sigma = 90, 0.5
    t = np.arange(n) / 30
    corners = np.stack([np.ravel(X + P_TAG) for X in points(rng, n)])
    p_true = np.stack([project(K, D, c.reshape(4, 3))[0].ravel() for c in corners])
    noise = rng.normal(0, sigma, p_true.shape)
    tick = {"t": t, "p": p_true + noise}
    gt = {
        "t": t,
        "theta": np.tile(THETA, (n, 1)),
        "d34": np.full(n, D34),
        "p_true": p_true,
        "corners_base": corners,
        "x_base": corners[:, :3],
    }
    visible = np.ones(n, bool)
    visible[10] = False
    T_hand_tag, P_tag = tag_mount(0.1, [0.0, 0.0, 0.05])  # the nuisance bound: no q logged here

    def inputs(data: DataModel) -> BoundInputs:
        return BoundInputs(K, data, T_hand_tag, P_tag, {})

    m = information_metrics(tick, gt, visible, 2.0, inputs(PAPER_DATA), 0.01, 0.002)
    assert "theta_crlb_rel_nuisance" not in m
    used = visible & (t < 2.0 - 1e-9)
    assert m["pixel_noise_std_measured"] == pytest.approx(np.sqrt(np.mean(noise[used][:, :2] ** 2)))
    expect = theta_crlb_rel(K, D, corners[used][:, :3], m["pixel_noise_std_measured"], PAPER_DATA)
    assert m["theta_crlb_rel"] == pytest.approx(expect, rel=1e-12)
    assert m["theta_crlb_rel_paper_data"] == m["theta_crlb_rel"]
    assert m["theta_error_over_bound"] == pytest.approx(0.01 / expect)
    assert m["d34_crlb_m"] is None and m["d34_error_over_bound"] is None  # d34 given
    tag_all = DataModel("tag", "all", "rigid", False)
    m2 = information_metrics(tick, gt, visible, 2.0, inputs(tag_all), 0.01, 0.002)
    assert m2["theta_crlb_rel_paper_data"] == pytest.approx(expect, rel=1e-12)
    assert m2["theta_crlb_rel"] < expect / 10  # four corners, every tick, six parameters
    # d34's bound, independently: the Fisher information of (w, t) from finite differences of
    # the projection of every corner the kind used, inverted, its t_z entry
    P = corners[visible].reshape(-1, 3)
    J = numeric_jacobian(lambda phi: project(K, rigid_D(phi), P)[0].ravel(), np.zeros(6))
    s = m2["pixel_noise_std_measured"]
    expect_d34 = np.sqrt(np.linalg.inv(J.T @ J / s**2)[5, 5])
    assert m2["d34_crlb_m"] == pytest.approx(expect_d34, rel=1e-4)
    assert m2["d34_error_over_bound"] == pytest.approx(0.002 / expect_d34, rel=1e-4)


def test_camera_from_tag_recovers_the_pose_from_any_pixel_layout(rng):
    """Planar PnP of the four corners gives D exactly (one of its two solutions), also for a
    strided pixel array such as the undistortion's output (a lab run failed on one)."""
    from clhbvs.camera import tag_facing_camera
    from clhbvs.estimators.ml import camera_from_tag

    R = rotvec_to_matrix([0.1, -0.05, 0.2]) @ tag_facing_camera(D)
    corners = np.array([0.35, -0.1, 0.5]) + P_TAG @ R.T
    pix, _ = project(K, D, corners)
    strided = (np.c_[pix, np.ones(4)] @ np.eye(3))[:, :2]  # as undistort returns them
    for p in (pix, strided):
        cands = camera_from_tag(K, p, corners)
        assert min(np.abs(c - D).max() for c in cands) < 1e-8


def test_efficiency_is_the_rms_over_runs(rng):
    """Draws of an efficient unbiased estimator whose covariance is dominated by two directions:
    the per-run ratios' median is well below 1, their RMS over runs is 1 (its bootstrap interval
    covers it); a biased estimator's RMS is above 1."""
    from clhbvs.report.efficiency import rms_over_runs

    sd = np.r_[1.0, 0.8, np.full(9, 0.05)]  # two directions carry 98 % of tr C
    draws = rng.normal(0, sd, (400, 11))
    ratios = np.linalg.norm(draws, axis=1) / np.sqrt(np.sum(sd**2))
    rms, lo, hi = rms_over_runs(list(ratios))
    assert np.median(ratios) < 0.9 and lo < 1.0 < hi and abs(rms - 1) < 0.08
    biased = np.linalg.norm(draws + 0.8, axis=1) / np.sqrt(np.sum(sd**2))
    assert rms_over_runs(list(biased))[1] > 1.5
    assert rms_over_runs([1.0]) is None and rms_over_runs([None, 2.0]) is None
    assert rms_over_runs(list(ratios)) == (rms, lo, hi)  # seeded: the same report each time
    # and whatever the runs' order (a sweep's rows follow its job ids, which a new config
    # field changes): the same bits
    for k in range(3):
        shuffled = ratios[np.random.default_rng(k).permutation(len(ratios))]
        assert rms_over_runs(list(shuffled))[1:] == (lo, hi)


def test_singular_information_is_told_by_rank_not_by_a_zero_pivot(rng):
    """A bound of too few frames is ∞ on every CPU: inv raises LinAlgError only for an exact
    zero pivot, which rounding rarely leaves (a 2-tick run gave a bound of 4e5 on one machine
    and ∞ on another). Rank-deficient informations whose parameters differ in units by 1e6 are
    singular; an ill-conditioned full-rank one (cond 1e11 by its units alone) is not."""
    from clhbvs.information import inverse_or_inf, singular

    J = rng.normal(size=(40, 5)) * [1.0, 1e3, 1e-3, 1.0, 1.0]
    J[:, 4] = J[:, 0] + 1e-3 * J[:, 1]  # a combination no data tell apart
    F = J.T @ J
    assert singular(F) and np.isinf(inverse_or_inf(F)).all()
    scale = np.array([1.0, 1e3, 1e-3, 1.0, 1.0])
    full = rng.normal(size=(40, 5)) * scale
    F = full.T @ full
    assert np.linalg.cond(F) > 1e11 and not singular(F)
    C = inverse_or_inf(F) * np.outer(scale, scale)  # in unit-free coordinates
    np.testing.assert_allclose(C, np.linalg.inv(F / np.outer(scale, scale)), rtol=1e-9)
    assert singular(np.diag([1.0, 0.0, 2.0])) and singular(np.diag([1.0, -1e-20, 2.0]))


@pytest.mark.parametrize("d34", [None, D34])
def test_the_pose_fit_keeps_the_batch_optimum_in_few_passes(rng, d34):
    """Kind ml's fit, fed a frame at a time as in a run (a step every 3 frames, 6 000 frames of
    the four corners at 1 px, started from a pose 2 % off): its estimate is the batch optimum
    (Levenberg–Marquardt to convergence on the same points) to within 0.003 of the Cramér–Rao
    bound, every 300 frames; and it read all points again only as often as the estimate moved
    its std: passes whose count grows with the log of the data (the last doubling adds a few),
    not one a step (2 000)."""
    fit = PoseFit(K, d34)
    frames = [(pix + rng.normal(0, 1.0, pix.shape), P) for pix, P in _tag_frames(rng, 6000)]
    m = 5 if d34 is not None else 6
    worst, half = 0.0, 0
    for k, (pix, P) in enumerate(frames, 1):
        fit.add(pix, P)
        if k == 15:
            fit.start(rigid_D(np.array([0.02, -0.01, 0.01, 0.03, -0.02, 0.01])))
            fit.iterate(10)
        elif k > 15 and k % 3 == 0:
            fit.iterate(1)
        if k > 15 and k % 300 == 0:
            batch = PoseFit(K, d34)
            for f in frames[:k]:
                batch.add(*f)
            batch.start(fit.D)
            batch.iterate(20)
            allP = np.concatenate([f[1] for f in frames[:k]])
            bound = theta_crlb_rel(K, D, allP, 1.0, DataModel("qe", "all", "rigid", m == 5))
            gap = np.linalg.norm((fit.D - batch.D).reshape(-1)[:11]) / np.linalg.norm(THETA)
            worst = max(worst, gap / bound)
        if k == 3000:
            half = fit.passes
    assert worst < 0.003, worst
    # a pass each time the data grow by ≈ 1 + 1/m (its move of 1 std): ≈ m ln(N/15) in all,
    # ≈ m ln 2 for the last doubling
    assert fit.passes <= 1.5 * m * np.log(6000 / 15), fit.passes
    assert fit.passes - half <= 1.5 * m * np.log(2) + 1, (half, fit.passes)


def _tag_frames(rng, n):
    from clhbvs.camera import tag_facing_camera

    R0 = tag_facing_camera(D)
    for _ in range(n):
        X = rng.uniform([0.2, -0.3, 0.35], [0.5, 0.1, 0.65])
        corners = X + P_TAG @ (rotvec_to_matrix(rng.normal(0, 0.15, 3)) @ R0).T
        yield project(K, D, corners)[0], corners
