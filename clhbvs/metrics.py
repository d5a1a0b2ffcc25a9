"""Run metrics computed from the log alone (``metrics.json``).

"Steady" statistics use the measured ticks from the freeze of the learning window Ψ_e on (the
first tick with ``window_frozen``; 30 s for a run whose window never froze), so the window
follows the config's T_e or the excitation freeze. Pixel and rotation errors are given twice:
measured (p − p_d, ϑ − ϑ_d: what the controller sees, noise included) and true (the noise-free
projection p_true and the true R̃ against the same desired values).
"""

from __future__ import annotations

import json

import numpy as np

from clhbvs.bound_metrics import BoundInputs, information_metrics
from clhbvs.recording import topics

# the log's fields compute_metrics reads (metrics_for_run decodes no others)
LOGGED_FIELDS = {
    topics.TICK: (
        *("t", "t_exposure", "target_visible", "window_frozen", "q", "qd", "p", "p_d"),
        *("e_v", "e_w", "vartheta_d", "z_hat", "z_d", "theta_hat", "d34_hat", "psi_min_eig"),
        *("eps_p", "eps_p_ref"),
    ),
    topics.GROUND_TRUTH: (
        *("t", "theta", "d34", "z", "p_true", "corners_base", "vartheta_true", "x_base"),
        "x_d_base",
    ),
}
STEADY_FROM_S = 30.0  # start of the steady window when Ψ_e never froze
TABLE1_TIMES_S = (31.0, 42.0, 53.0, 64.0, 75.0, 86.0, 95.0, 100.0)
CONVERGED_REL_ERROR = 0.01


def theta_rel_error(theta_hat: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """‖θ̃‖/‖θ‖ per tick.  theta_hat, theta: (T, 11) → (T,)"""
    return np.linalg.norm(theta_hat - theta, axis=1) / np.linalg.norm(theta, axis=1)


def convergence_time(t: np.ndarray, rel: np.ndarray, tol: float = CONVERGED_REL_ERROR):
    """First time after which rel stays below tol (None if it never does)."""
    above = np.nonzero(rel >= tol)[0]
    if len(above) == 0:
        return float(t[0])
    if above[-1] == len(t) - 1:
        return None
    return float(t[above[-1] + 1])


def _scale_fit(theta_hat: np.ndarray, theta: np.ndarray) -> dict:
    """θ̂/θ per entry (None where θ_i = 0) and the best scale c with θ̂ ≈ c θ (NOTES: the d34
    scale effect gives c = d34_used / d34_true), with the residual relative to ‖θ‖."""
    ratio = [float(a / b) if abs(b) > 1e-9 else None for a, b in zip(theta_hat, theta)]
    c = float(theta_hat @ theta / (theta @ theta))
    resid = float(np.linalg.norm(theta_hat - c * theta) / np.linalg.norm(theta))
    return {"theta_ratio_final": ratio, "theta_scale_final": c, "theta_scale_residual": resid}


def _path_error(gt: dict, steady_stat) -> dict:
    """‖x − x_d‖ of Q_e in {B}: the actual path against the designed one (Fig. 3). With the
    desired features made through D̂_r it carries the calibration's error; with the truth,
    only the tracking error."""
    if "x_base" not in gt or "x_d_base" not in gt:
        return {}
    err = np.linalg.norm(gt["x_base"] - gt["x_d_base"], axis=1)
    return {
        "base_path_error_mean_steady_m": steady_stat(err, np.mean),
        "base_path_error_max_steady_m": steady_stat(err, np.max),
    }


def theta_ref_from_setup(setup: dict[str, str]) -> np.ndarray | None:
    """θ̂_r of the calibrated D̂_r stored in a log's set-up metadata (None if absent)."""
    if "D_ref" not in setup:
        return None
    return np.array(json.loads(setup["D_ref"]), float).reshape(-1)[:11]


def _true_errors(tick: dict, gt: dict, steady_stat) -> dict:
    """Q_e's noise-free pixel (at the image's exposure) against the desired pixel of the tick
    (what the law compares), and against the desired pixel of the exposure's instant (p_d
    interpolated at t_exposure: where the tag was against where it should have been then,
    without the latency's lead) and the two desired pixels against each other (the latency's
    lead: the first one's value for a tag on its desired pixel at every instant); the true R̃
    against R̃_d."""
    out = {}
    rms = lambda x: np.sqrt(np.mean(x**2))  # noqa: E731
    if "p_true" in gt:
        err = np.linalg.norm(gt["p_true"][:, :2] - tick["p_d"][:, :2], axis=1)
        out["pixel_error_true_rms_steady"] = steady_stat(err, rms)
        out["pixel_error_true_max_steady"] = steady_stat(err, np.max)
        if "t_exposure" in tick:
            t, te = tick["t"], tick["t_exposure"]
            p_d = np.stack([np.interp(te, t, tick["p_d"][:, i]) for i in range(2)], axis=1)
            err = np.linalg.norm(gt["p_true"][:, :2] - p_d, axis=1)
            out["pixel_error_true_same_instant_rms_steady"] = steady_stat(err, rms)
            # the tick's error of a tag on its desired pixel at every instant: that one's floor
            lead = np.linalg.norm(p_d - tick["p_d"][:, :2], axis=1)
            out["pixel_latency_lead_rms_steady"] = steady_stat(lead, rms)
    if "vartheta_true" in gt:
        err = np.linalg.norm(gt["vartheta_true"] - tick["vartheta_d"], axis=1)
        out["rotation_error_true_mean_steady"] = steady_stat(err, np.mean)
    return out


def _table1(t, z_hat, z, z_d, rel, rel_ref) -> list[dict]:
    """Table I's rows: the depths and the parameter errors at TABLE1_TIMES_S."""
    rows = []
    for ts in TABLE1_TIMES_S:
        if ts > t[-1] + 1e-9:
            continue
        k = int(np.argmin(np.abs(t - ts)))
        rows.append(
            {
                "t_s": ts,
                "z_hat_m": float(z_hat[k]),
                "z_m": float(z[k]),
                "z_d_m": float(z_d[k]),
                "theta_rel_error_pct": float(100.0 * rel[k]),
                "theta_rel_error_vs_reference_pct": None
                if rel_ref is None
                else float(100.0 * rel_ref[k]),
            }
        )
    return rows


def _prediction_errors(tick: dict, t_frozen: float) -> dict:
    """Mean ‖ε_p‖ after the learning window froze, with θ̂ and with the calibrated θ̂_r."""
    after = tick["t"] >= t_frozen

    def mean(x: np.ndarray) -> float | None:
        return float(np.mean(np.linalg.norm(x[after], axis=1))) if after.any() else None

    return {
        "eps_p_mean_after_te": mean(tick["eps_p"]),
        "eps_p_ref_mean_after_te": mean(tick["eps_p_ref"]),
    }


def _d_errors(tick: dict, gt: dict) -> dict:
    """The errors θ leaves out: d34's (m, signed: d̂34 − d34) and ‖D̂ − D‖/‖D‖ over all 12
    entries of D = [θ; d34]."""
    if "d34_hat" not in tick:  # logs made before d34_hat was logged
        return {}
    d34_hat, d34 = float(tick["d34_hat"][-1]), float(gt["d34"][-1])
    D_hat = np.append(tick["theta_hat"][-1], d34_hat)
    D = np.append(gt["theta"][-1], d34)
    return {
        "d34_error_final_m": d34_hat - d34,
        "D_rel_error_final": float(np.linalg.norm(D_hat - D) / np.linalg.norm(D)),
    }


def _after_30s(t: np.ndarray, visible: np.ndarray, pix_err: np.ndarray, depth_err) -> dict:
    """Two steady statistics from t = 30 s whenever Ψ_e froze (or not): runs whose window
    freezes late, or is relearnt, compared over one window."""
    late = (t >= STEADY_FROM_S - 1e-9) & visible
    if not late.any():
        return {"pixel_error_rms_after_30s": None, "depth_estimation_error_max_after_30s_m": None}
    return {
        "pixel_error_rms_after_30s": float(np.sqrt(np.mean(pix_err[late] ** 2))),
        "depth_estimation_error_max_after_30s_m": float(np.max(depth_err[late])),
    }


def compute_metrics(
    log: dict[str, dict[str, np.ndarray]],
    theta_ref: np.ndarray | None = None,
    bound: BoundInputs | None = None,
) -> dict:
    """Every metric of metrics.json from a decoded log; ``theta_ref`` (θ̂_r of D̂_r) adds the
    paper's ‖θ̂ − θ̂_r‖/‖θ̂_r‖ (Table I's last row); ``bound`` (bound_inputs) adds
    the Cramér–Rao bounds of θ and d34 and this run's errors over them. ``theta_rel_error_*``
    leaves d34 out: ``d34_error_final_m`` and ``D_rel_error_final`` (all 12 entries) say it."""
    tick, gt = log[topics.TICK], log[topics.GROUND_TRUTH]
    n = min(len(tick["t"]), len(gt["t"]))  # a cut log may end between a tick's messages
    tick, gt = {k: v[:n] for k, v in tick.items()}, {k: v[:n] for k, v in gt.items()}
    t = tick["t"]
    if len(t) == 0:  # e.g. a run stopped by a guard at its first tick
        return {"sim_duration_s": 0.0, "n_ticks": 0, "table1": []}
    theta = gt["theta"]
    rel = theta_rel_error(tick["theta_hat"], theta)
    z, z_hat, z_d = gt["z"], tick["z_hat"], tick["z_d"]
    visible = tick["target_visible"] > 0.5
    frozen = np.nonzero(tick["window_frozen"] > 0.5)[0]
    steady_from = float(t[frozen[0]]) if len(frozen) else STEADY_FROM_S
    steady = (t >= steady_from - 1e-9) & visible  # measured ticks only
    pix_err = np.linalg.norm(tick["e_v"][:, :2], axis=1)
    rot_err = np.linalg.norm(tick["e_w"], axis=1)

    def steady_stat(x: np.ndarray, fn) -> float | None:
        return float(fn(x[steady])) if steady.any() else None

    rel_ref = None
    if theta_ref is not None:
        rel_ref = np.linalg.norm(tick["theta_hat"] - theta_ref, axis=1) / np.linalg.norm(theta_ref)
    table1 = _table1(t, z_hat, z, z_d, rel, rel_ref)
    return {
        "sim_duration_s": float(t[-1]),
        "n_ticks": len(t),
        "theta_true": theta[-1].tolist(),
        "theta_hat_final": tick["theta_hat"][-1].tolist(),
        "theta_rel_error_initial": float(rel[0]),
        "theta_rel_error_final": float(rel[-1]),
        "theta_rel_error_vs_reference_final": None if rel_ref is None else float(rel_ref[-1]),
        **_scale_fit(tick["theta_hat"][-1], theta[-1]),
        "d34_true": float(gt["d34"][-1]),
        "d34_final": float(tick["d34_hat"][-1]) if "d34_hat" in tick else None,
        **_d_errors(tick, gt),
        "theta_convergence_time_s": convergence_time(t, rel),
        "pixel_error_rms_steady": steady_stat(pix_err, lambda x: np.sqrt(np.mean(x**2))),
        "pixel_error_max_steady": steady_stat(pix_err, np.max),
        "steady_from_s": steady_from,
        "rotation_error_mean_steady": steady_stat(rot_err, np.mean),
        "depth_tracking_error_max_steady_m": steady_stat(np.abs(z - z_d), np.max),
        "depth_estimation_error_max_steady_m": steady_stat(np.abs(z_hat - z), np.max),
        **_after_30s(t, visible, pix_err, np.abs(z_hat - z)),
        "psi_min_eig_frozen": float(tick["psi_min_eig"][frozen[0]]) if len(frozen) else None,
        **_prediction_errors(tick, float(t[frozen[0]]) if len(frozen) else np.inf),
        **_true_errors(tick, gt, steady_stat),
        **_path_error(gt, steady_stat),
        **(
            {}
            if bound is None
            else information_metrics(
                tick,
                gt,
                visible,
                float(t[frozen[0]]) if len(frozen) else None,
                bound,
                rel[-1],
                _d_errors(tick, gt).get("d34_error_final_m"),
            )
        ),
        "target_lost_time_s": float(np.sum(~visible) * (t[1] - t[0])) if len(t) > 1 else 0.0,
        "target_lost_count": int(np.sum(np.diff(visible.astype(int)) == -1) + (not visible[0])),
        "table1": table1,
    }
