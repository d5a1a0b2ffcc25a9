"""Run metrics computed from the log alone (``metrics.json``).

"Steady" statistics use the measured ticks from the freeze of the learning window Ψ_e on (the
first tick with ``window_frozen``; 30 s for a run whose window never froze), so the window
follows the config's T_e or the excitation freeze. Pixel and rotation errors are given twice:
measured (p − p_d, ϑ − ϑ_d: what the controller sees, noise included) and true (the noise-free
projection p_true and the true R̃ against the same desired values).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace

import numpy as np

from clhbvs.arm_model import PandaKinematics
from clhbvs.camera import D_from_theta
from clhbvs.estimators import data_model
from clhbvs.information import PAPER_DATA, DataModel, d34_crlb, theta_crlb_rel
from clhbvs.learnt import LABELS, true_nuisances
from clhbvs.nuisance import (
    BLOCKS,
    Frames,
    block_slices,
    frames_of,
    nuisance_std,
    pose_bound,
    sensor_rows,
    theta_d34_bound,
)
from clhbvs.recording import topics

# the bound's unknowns: K, k1 k2, joints 2–7, the clock offset, the tag's mount and size; and
# where the lab has them, its camera clock's drift, a rolling shutter's readout time and the
# arm's link errors (these with their prior only: without, 7 of their 18 directions are a
# camera translation, the mount's shift or a neighbouring joint's)
NUISANCES = ("intrinsics", "distortion", "joints", "clock", "mount", "tag_size")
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


@dataclass(frozen=True)
class BoundInputs:
    """What the bounds need besides the log: K̂ (the set-up metadata), the data the configured
    estimator learns from, and for the nuisance bound the lab's nominal tag mount and its
    stated uncertainties (nuisance.py's prior_std) — or, for a kind with priors of its own
    (kind bundle: the clock's, drift's and readout's too), those —, the nuisance blocks the lab
    has (its camera's drift and readout where camera.clock_drift_ppm, camera.readout_s are not
    0, the link errors where robot.link_error_std_m is not) and the image height (a corner's
    row)."""

    K: np.ndarray
    data: DataModel
    T_hand_tag: np.ndarray
    P_tag: np.ndarray
    prior_std: dict[str, np.ndarray]
    nuisances: tuple[str, ...] = NUISANCES
    height_px: int = 480
    learnt: dict[str, str] | None = None  # the log's ``learnt`` record (learnt.py), if any
    dist: tuple[float, ...] = (0.0,) * 5  # the lab's lens estimate: the bound is of raw pixels


def bound_inputs(
    setup: dict[str, str], cfg, learnt: dict[str, str] | None = None
) -> BoundInputs | None:
    """The bounds' inputs from a log's set-up metadata and its config (None without K̂), and
    its ``learnt`` record where it has one."""
    if "K" not in setup:
        return None
    from clhbvs.lab import Intrinsics
    from clhbvs.robot import tag_mount

    K = np.array(json.loads(setup["K"]), float)
    cal, tag = cfg.calibration, cfg.robot.tag
    T_hand_tag, P_tag = tag_mount(tag.size_m, tag.center_in_hand_m)
    f = cal.focal_error_rel * np.array([K[0, 0], K[1, 1]])
    prior = {
        "intrinsics": np.r_[f, np.full(2, cal.principal_point_error_px / np.sqrt(2.0))],
        "distortion": cal.distortion_error_rel * np.abs(np.asarray(cfg.camera.distortion[:2])),
        "joints": np.full(6, cfg.robot.joint_offset_std_rad),
        "mount": np.r_[
            np.full(3, tag.mount_error_std_m), np.full(3, np.deg2rad(tag.mount_error_std_deg))
        ],
        "tag_size": np.array([tag.size_error_std_m]),
        "links": np.full(BLOCKS["links"], cfg.robot.link_error_std_m),
    }  # the clock offset, its drift and the readout time: no stated spread, no prior
    own = getattr(cfg.estimator, "nuisance_prior", None)
    if own is not None:  # a kind with priors of its own (kind bundle): its bound counts them
        prior = own(K)
    cam = cfg.camera
    nuisances = NUISANCES + ("drift",) * (cam.clock_drift_ppm != 0.0)
    nuisances += ("readout",) * (cam.readout_s > 0.0)
    nuisances += ("links",) * (cfg.robot.link_error_std_m > 0.0)
    dist = Intrinsics.drawn(cal, cfg.camera.K, cfg.camera.distortion).dist
    return BoundInputs(
        K, data_model(cfg.estimator), T_hand_tag, P_tag, prior, nuisances, cam.height_px,
        learnt, dist,
    )  # fmt: skip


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


def _bound(tick: dict, gt: dict, used: np.ndarray, K: np.ndarray, data: DataModel) -> dict:
    """The Cramér–Rao bound of θ for the pixels an estimator was given (``used`` ticks, the
    points and model of ``data``) at the final true θ, with the pixel noise measured in the log
    (p − p_true over those pixels: the injected or the rendered detector's)."""
    n_pts = 1 if data.points == "qe" else 4
    if "corners_base" in gt:
        P = gt["corners_base"].reshape(len(gt["t"]), 4, 3)[:, :n_pts]
    elif n_pts == 1 and "x_base" in gt:  # runs logged before corners_base
        P = gt["x_base"][:, None, :]
    else:
        return {}
    if "p_true" not in gt or not used.any():
        return {}
    noise = (tick["p"] - gt["p_true"])[used][:, : 2 * n_pts]
    sigma = float(np.sqrt(np.mean(noise**2)))
    out: dict[str, float | None] = {"pixel_noise_std_measured": sigma}
    if sigma <= 0.0:  # noise-free: no bound to speak of
        return out
    D = D_from_theta(gt["theta"][-1], float(gt["d34"][-1]))
    out["crlb"] = theta_crlb_rel(K, D, P[used].reshape(-1, 3), sigma, data)
    out["d34_crlb"] = d34_crlb(K, D, P[used].reshape(-1, 3), sigma, data)
    return out


def information_metrics(
    tick: dict,
    gt: dict,
    visible,
    t_frozen: float | None,
    bound: BoundInputs,
    rel_final: float,
    d34_error: float | None,
) -> dict:
    """theta_crlb_rel (the estimator's own data), theta_crlb_rel_paper_data (the paper's: Q_e
    inside the learning window, d34 given), theta_error_over_bound = this run's final ‖θ̃‖/‖θ‖
    over the first (one draw of a ratio whose RMS over runs is the efficiency, ≥ 1 for an
    unbiased estimator), and d34's bound (m) and error over it for a kind that estimates d34;
    then the nuisance bounds (nuisance_metrics)."""
    K, data = bound.K, bound.data
    t = tick["t"]
    learning = visible & (t < (np.inf if t_frozen is None else t_frozen - 1e-9))
    own = _bound(tick, gt, learning if data.window == "learning" else visible, K, data)
    paper = own if data == PAPER_DATA else _bound(tick, gt, learning, K, PAPER_DATA)
    crlb, d34_bound = own.get("crlb"), own.get("d34_crlb")
    return {
        "pixel_noise_std_measured": own.get("pixel_noise_std_measured"),
        "theta_crlb_rel": crlb,
        "theta_crlb_rel_paper_data": paper.get("crlb"),
        "theta_error_over_bound": _over(rel_final, crlb),
        "d34_crlb_m": d34_bound,
        "d34_error_over_bound": _over(d34_error, d34_bound),
        **_over_nuisance_bound(nuisance_metrics(tick, gt, visible, bound), rel_final, d34_error),
    }


def _over(error: float | None, bound: float | None) -> float | None:
    """|error| / bound, None without an error or a finite positive bound (too few frames)."""
    if error is None or not bound or not np.isfinite(bound):
        return None
    return float(abs(error) / bound)


def _over_nuisance_bound(m: dict, rel_final: float, d34_error: float | None) -> dict:
    """The nuisance bounds and this run's errors over the Bayesian one (one draw each of the
    ratios whose RMS over runs is the efficiency against the bound that counts the
    nuisances)."""
    th, d34 = m.get("theta_crlb_rel_nuisance_prior"), m.get("d34_crlb_nuisance_prior_m")
    return {
        **m,
        "theta_error_over_nuisance_bound": _over(rel_final, th),
        "d34_error_over_nuisance_bound": _over(d34_error, d34),
    }


def logged_frames(tick: dict, gt: dict, used: np.ndarray, bound: BoundInputs) -> Frames:
    """The nuisance bound's frames of the ticks ``used`` (a mask over the first len(used)):
    the nominal arm at the logged joint readings, the ticks' times, the corners' sensor rows."""
    n = len(used)
    arm = PandaKinematics(bound.T_hand_tag)
    frames = frames_of(arm, tick["q"][:n][used], tick["qd"][:n][used], bound.P_tag)
    rows = sensor_rows(gt["p_true"][:n][used][:, 1::2], bound.height_px)
    return replace(frames, times=tick["t"][:n][used], rows=rows)


def nuisance_metrics(tick: dict, gt: dict, visible: np.ndarray, bound: BoundInputs) -> dict:
    """The bound of θ and d34 from the four corners of every measured tick when K, k1, k2, the
    offsets of joints 2–7, the clock offset, the tag's mount and size — and where the camera
    has them its clock's drift and readout time — are unknown too (nuisance.py), at the final true
    θ and the corners' measured noise: ``theta_crlb_rel_nuisance`` / ``d34_crlb_nuisance_m``
    without a prior (the Schur complement), ``…_prior`` with the lab's stated uncertainties
    (calibration.focal_error_rel, principal_point_error_px, distortion_error_rel,
    robot.joint_offset_std_rad; or the kind's own priors, bound_inputs) as priors — the Bayesian
    bound; a spread of 0 is a known
    parameter. Beside them ``theta_crlb_rel_corners``: the same data with nothing unknown."""
    logged = "corners_base" in gt and "p_true" in gt and "q" in tick and "qd" in tick
    if not logged or not visible.any():
        return {}
    sigma = float(np.sqrt(np.mean((tick["p"] - gt["p_true"])[visible] ** 2)))
    if sigma <= 0.0:
        return {}
    frames = logged_frames(tick, gt, visible, bound)
    D = D_from_theta(gt["theta"][-1], float(gt["d34"][-1]))
    out = {}
    identifiable = tuple(n for n in bound.nuisances if n != "links")  # links: with a prior
    for name, nu, prior in (
        ("corners", (), None),
        ("nuisance", identifiable, None),
        ("nuisance_prior", bound.nuisances, bound.prior_std),
    ):
        C = pose_bound(bound.K, D, frames, sigma, nu, prior, bound.dist)
        out[f"theta_crlb_rel_{name}"], out[f"d34_crlb_{name}_m"] = theta_d34_bound(C, D)
    if bound.learnt is not None:
        std = nuisance_std(bound.K, D, frames, sigma, bound.nuisances, bound.prior_std, bound.dist)
        out |= learnt_metrics(bound, std)
    return out


def learnt_metrics(bound: BoundInputs, std: np.ndarray) -> dict:
    """The learnt nuisances of learnt.LABELS against their truth (learnt.true_nuisances) and
    the Bayesian nuisance bound's marginal std ``std``
    (in bound.nuisances' order): ``nuisance_error`` ν̂ − ν, ``nuisance_bound_std`` and
    ``nuisance_error_over_bound`` (one draw each of ratios whose RMS over runs is ≥ 1 for an
    unbiased estimator), per parameter name."""
    assert bound.learnt is not None
    record = bound.learnt
    est_at, std_at = block_slices(json.loads(record["blocks"])), block_slices(bound.nuisances)
    nu_hat = np.array(json.loads(record["estimate"]), float)
    nu = true_nuisances(record, bound.K)
    err, sd, ratio = {}, {}, {}
    for block, labels in LABELS.items():
        if block not in est_at or block not in std_at:
            continue
        e = nu_hat[est_at[block]] - nu[est_at[block]]
        for name, ei, si in zip(labels, e, std[std_at[block]]):
            err[name], sd[name] = float(ei), float(si)
            ratio[name] = float(ei / si) if 0 < si < np.inf else None
    return {"nuisance_error": err, "nuisance_bound_std": sd, "nuisance_error_over_bound": ratio}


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
