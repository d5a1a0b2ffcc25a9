"""metrics.py on a hand-built log whose answers are known."""

import numpy as np
import pytest

from clhbvs.camera import theta_from_D
from clhbvs.metrics import compute_metrics, convergence_time
from clhbvs.recording import topics

DT = 0.5


def hand_log() -> dict:
    """40 s at 2 Hz: θ = 1, θ̂ 10 % off until 12 s then 0.5 % off; e_v = (3, 4, ·) (5 px) but
    (30, 40) on two lost ticks in the steady phase (from the freeze of Ψ_e at 25 s, λ_min 7);
    the true pixel is 1 px from p_d, the true rotation 0.02 rad from ϑ_d."""
    t = np.arange(0.0, 40.0 + 1e-9, DT)
    n = len(t)
    theta = np.ones((n, 11))
    theta_hat = theta * np.where(t < 12.0, 1.1, 1.005)[:, None]
    e_v = np.tile([3.0, 4.0, 0.1], (n, 1))
    visible = np.ones(n)
    lost = (t == 33.0) | (t == 33.5) | (t == 5.0)  # two losses: one tick at 5 s, two at 33 s
    visible[lost] = 0.0
    e_v[lost] = [30.0, 40.0, 0.0]  # outliers that a steady statistic must not see
    e_w = np.tile([0.0, 0.03, 0.04], (n, 1))  # ‖e_ω‖ = 0.05
    z = np.full(n, 1.5)
    z_d = z + np.where(t > 35.0, 0.004, -0.002)  # |z − z_d| ≤ 4 mm in the steady phase
    z_hat = z + 0.001 * np.sin(t)
    frozen = (t >= 25.0).astype(float)
    psi = np.where(t >= 25.0, 7.0, t / 5)
    eps = np.tile([0.6, 0.8, 0.0], (n, 1))  # ‖ε_p‖ = 1 with θ̂
    eps_ref = np.tile([0.0, 3.0, 4.0], (n, 1))  # = 5 with θ̂_r
    tick = {
        "t": t,
        "theta_hat": theta_hat,
        "d34_hat": np.full(n, 1.8),
        "e_v": e_v,
        "e_w": e_w,
        "z_hat": z_hat,
        "z_d": z_d,
        "target_visible": visible,
        "window_frozen": frozen,
        "psi_min_eig": psi,
        "eps_p": eps,
        "eps_p_ref": eps_ref,
    }
    x_d = np.c_[0.3 + 0.001 * t, np.zeros(n), np.full(n, 0.5)]
    x = x_d + np.where(t >= 36.0, 0.02, 0.01)[:, None] * np.array([0.6, 0.0, 0.8])  # 1 or 2 cm
    p_d = np.tile([300.0, 200.0] * 4, (n, 1))
    p_true = p_d + np.r_[0.6, 0.8, np.zeros(6)]  # Q_e 1 px off
    tick.update(p_d=p_d, vartheta_d=np.tile([0.1, 0.0, 0.0], (n, 1)))
    v_true = np.tile([0.1, 0.0, 0.02], (n, 1))
    truth = {"t": t, "theta": theta, "z": z, "d34": np.full(n, 1.83), "x_base": x, "x_d_base": x_d}
    truth.update(p_true=p_true, vartheta_true=v_true)
    return {topics.TICK: tick, topics.GROUND_TRUTH: truth}


def test_metrics_of_a_hand_built_log():
    theta_ref = np.full(11, 1.02)  # θ̂_r 2 % off the truth
    m = compute_metrics(hand_log(), theta_ref)
    assert m["steady_from_s"] == 25.0  # the freeze of Ψ_e
    assert m["sim_duration_s"] == 40.0 and m["n_ticks"] == 81
    assert m["theta_rel_error_initial"] == pytest.approx(0.1)
    assert m["theta_rel_error_final"] == pytest.approx(0.005)
    assert m["theta_convergence_time_s"] == 12.0
    assert m["theta_scale_final"] == pytest.approx(1.005) and m["theta_scale_residual"] < 1e-12
    assert m["theta_ratio_final"] == pytest.approx([1.005] * 11)
    assert m["pixel_error_rms_steady"] == pytest.approx(5.0)  # the lost ticks left out
    assert m["pixel_error_max_steady"] == pytest.approx(5.0)
    assert m["rotation_error_mean_steady"] == pytest.approx(0.05)
    assert m["depth_tracking_error_max_steady_m"] == pytest.approx(0.004)
    ts = [x for x in np.arange(25.0, 40.01, 0.5) if x not in (33.0, 33.5)]  # measured ones
    assert m["depth_estimation_error_max_steady_m"] == pytest.approx(
        0.001 * np.abs(np.sin(ts)).max()
    )
    assert m["psi_min_eig_frozen"] == 7.0
    assert m["eps_p_mean_after_te"] == pytest.approx(1.0)
    assert m["eps_p_ref_mean_after_te"] == pytest.approx(5.0)
    assert m["target_lost_count"] == 2 and m["target_lost_time_s"] == pytest.approx(3 * DT)
    assert m["d34_true"] == 1.83 and m["d34_final"] == 1.8
    assert m["base_path_error_max_steady_m"] == pytest.approx(0.02)
    assert m["pixel_error_true_rms_steady"] == pytest.approx(1.0)
    assert m["rotation_error_true_mean_steady"] == pytest.approx(0.02)
    # the paper's row: ‖θ̂ − θ̂_r‖/‖θ̂_r‖ = |1.005 − 1.02| / 1.02 at the end
    assert m["theta_rel_error_vs_reference_final"] == pytest.approx(0.015 / 1.02)
    n1, n2 = len([x for x in ts if x < 36.0]), len([x for x in ts if x >= 36.0])
    assert m["base_path_error_mean_steady_m"] == pytest.approx((0.01 * n1 + 0.02 * n2) / len(ts))
    rows = {r["t_s"]: r for r in m["table1"]}
    assert sorted(rows) == [31.0]  # the only Table I time within 40 s
    assert rows[31.0]["theta_rel_error_pct"] == pytest.approx(0.5)
    assert rows[31.0]["z_d_m"] == pytest.approx(1.498)
    assert rows[31.0]["theta_rel_error_vs_reference_pct"] == pytest.approx(100 * 0.015 / 1.02)
    assert compute_metrics(hand_log())["theta_rel_error_vs_reference_final"] is None


def test_the_same_instant_pixel_error_takes_the_latency_out():
    """Q_e moving at 30 px/s (3-4-5) seen 0.05 s late: a tag that was where it should have been
    at each exposure is 1.5 px off the tick's desired pixel and 0 px off the desired pixel of
    its instant (the latency's lead, 1.5 px, is the first one's floor); a tag on the tick's
    desired pixel is the reverse."""
    log = hand_log()
    tick, gt = log[topics.TICK], log[topics.GROUND_TRUTH]
    t, latency = tick["t"], 0.05
    p_of = lambda s: np.c_[300.0 + 18.0 * s, 200.0 + 24.0 * s, np.zeros((len(s), 6))]  # noqa: E731
    tick.update(p_d=p_of(t), t_exposure=t - latency)
    gt["p_true"] = p_of(t - latency)
    m = compute_metrics(log)
    assert m["pixel_error_true_rms_steady"] == pytest.approx(30.0 * latency)
    assert m["pixel_error_true_same_instant_rms_steady"] == pytest.approx(0.0, abs=1e-9)
    assert m["pixel_latency_lead_rms_steady"] == pytest.approx(30.0 * latency)  # its floor
    gt["p_true"] = p_of(t)
    m = compute_metrics(log)
    assert m["pixel_error_true_rms_steady"] == pytest.approx(0.0, abs=1e-9)
    assert m["pixel_error_true_same_instant_rms_steady"] == pytest.approx(30.0 * latency)


def test_theta_ref_comes_from_the_setup_metadata():
    import json

    from clhbvs.metrics import theta_ref_from_setup

    D = np.arange(12.0).reshape(3, 4)
    assert np.array_equal(theta_ref_from_setup({"D_ref": json.dumps(D.tolist())}), theta_from_D(D))
    assert theta_ref_from_setup({}) is None


def test_convergence_time_edges():
    t = np.arange(5.0)
    assert convergence_time(t, np.array([0.0, 0, 0, 0, 0])) == 0.0  # always below
    assert convergence_time(t, np.array([1.0, 1, 0, 1, 0])) == 4.0  # the last entry counts
    assert convergence_time(t, np.array([0.0, 0, 0, 0, 1])) is None  # above at the end


def test_the_after_30s_statistics_start_at_30_s_wherever_the_window_froze():
    """From t = 30 s whatever the freeze (25 s here, or never, or late at 38 s), measured ticks
    only: the same numbers for the three; the steady ones move with the freeze."""
    ts = [x for x in np.arange(30.0, 40.01, 0.5) if x not in (33.0, 33.5)]
    want_depth = 0.001 * np.abs(np.sin(ts)).max()
    log = hand_log()
    tick = log[topics.TICK]
    tick["e_v"][tick["t"] >= 38.0, :2] = [6.0, 8.0]  # 10 px over the last 5 ticks
    late = np.array([10.0 if x >= 38.0 else 5.0 for x in ts])
    for frozen_at in (25.0, None, 38.0):
        tick["window_frozen"] = (tick["t"] >= (frozen_at or 1e9)).astype(float)
        m = compute_metrics(log)
        assert m["pixel_error_rms_after_30s"] == pytest.approx(np.sqrt(np.mean(late**2)))
        assert m["depth_estimation_error_max_after_30s_m"] == pytest.approx(want_depth)
    assert m["pixel_error_rms_steady"] == pytest.approx(10.0)  # from the freeze at 38 s
    tick["target_visible"][tick["t"] >= 30.0] = 0.0
    m = compute_metrics(log)
    assert (
        m["pixel_error_rms_after_30s"] is None
        and m["depth_estimation_error_max_after_30s_m"] is None
    )
