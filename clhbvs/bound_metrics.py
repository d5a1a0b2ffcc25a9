"""The bounds' part of ``metrics.json``: the Cramér–Rao bound of θ and d34 for the data the
run's estimator was given (information.py), the nuisance bound (nuisance.py) with K, the lens,
the joint offsets, the clock, the tag's mount and size unknown too, and this run's errors over
them; for a kind that learns nuisances, theirs against the truth and the bound.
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
    marginal_std,
    of_blocks,
    pixel_jacobian,
    schur_bound,
    sensor_rows,
    theta_d34_bound,
    with_prior,
)

# the bound's unknowns: K, k1 k2, joints 2–7, the clock offset, the tag's mount and size; and
# where the lab has them, its camera clock's drift, a rolling shutter's readout time and the
# arm's link errors (these with their prior only: without, 7 of their 18 directions are a
# camera translation, the mount's shift or a neighbouring joint's)
NUISANCES = ("intrinsics", "distortion", "joints", "clock", "mount", "tag_size")
CHUNK_TICKS = 2048  # the nuisance bound's data, a block of ticks at a time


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
    D = D_from_theta(gt["theta"][-1], float(gt["d34"][-1]))
    F_all = _data_information(tick, gt, visible, bound, D) / sigma**2
    out = {}
    identifiable = tuple(n for n in bound.nuisances if n != "links")  # links: with a prior
    for name, nu, prior in (
        ("corners", (), None),
        ("nuisance", identifiable, None),
        ("nuisance_prior", bound.nuisances, bound.prior_std),
    ):
        F, _ = with_prior(of_blocks(F_all, bound.nuisances, nu), nu, prior)
        C = schur_bound(F)
        out[f"theta_crlb_rel_{name}"], out[f"d34_crlb_{name}_m"] = theta_d34_bound(C, D)
    if bound.learnt is not None:
        std = marginal_std(*with_prior(F_all, bound.nuisances, bound.prior_std))
        out |= learnt_metrics(bound, std)
    return out


def _data_information(
    tick: dict, gt: dict, visible: np.ndarray, bound: BoundInputs, D: np.ndarray
) -> np.ndarray:
    """Σ JᵀJ over (w, t, bound.nuisances) of the visible ticks' corners, CHUNK_TICKS ticks at
    a time: the memory it takes is a block's, not the run's."""
    F = np.zeros((6 + sum(BLOCKS[n] for n in bound.nuisances),) * 2)
    for start in range(0, len(visible), CHUNK_TICKS):
        used = np.zeros(len(visible), bool)
        used[start : start + CHUNK_TICKS] = visible[start : start + CHUNK_TICKS]
        if used.any():
            frames = logged_frames(tick, gt, used, bound)
            J = pixel_jacobian(bound.K, D, frames, bound.nuisances, bound.dist)
            F += J.T @ J
    return F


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
