"""The Cramér–Rao bound of θ and d34 when more than the pose is unknown: the intrinsics, the
lens's residual distortion, the joint offsets, the camera's clock offset, the tag's mount and
size.

Joint 1's offset is left out: its axis is {B}'s z through the origin, so an offset δ₁ turns every
point as D Rz(δ₁) would — the same pixels from another D. No data tell them apart (the joint-1
column of the Jacobian lies in the pose's columns); the learnt D, like a hand–eye calibration's,
carries δ₁. The joints block is joints 2–7.

A corner c of the tag at frame k is seen at the raw pixel p = f x_d + c_xy, x_d = d(x_n) the
lens's Brown–Conrady map (the lab's estimate, its k1 and k2 moved by the distortion block) of
the normalised point x_n of X_c = R X + t, X = X_c(q_k + δq, t_k + δt) from the arm's
kinematics; without a lens, x_d = x_n. Around the lab's values (the offsets 0) the pixel
Jacobian over φ = (w, t, ν) is, with A = ∂p/∂X_c = K₂ (∂x_d/∂x_n) ∂x_n/∂X_c,

    ∂p/∂(w, t) = A [−[R X]×, I],   ∂p/∂(f_x, f_y, c_x, c_y) = [[x_d, 0, 1, 0], [0, y_d, 0, 1]],
    ∂p/∂k_i = K₂ x_n r^(2i),   ∂p/∂δq = A R J_c,   ∂p/∂δt = A R J_c q̇,
    ∂p/∂(δm, δφ) = A R R_bh [I, −[r_h − c]×],   ∂p/∂s = A R R_bh ∂r_h/∂s,
    ∂p/∂β = A R J_c q̇ t,   ∂p/∂ρ = A R J_c q̇ r,

K₂ the intrinsics' 2 × 2 part, J_c = J_v − [R_tag P_c]× J_w the corner's Jacobian in {B}, r_h
the corner in the hand frame, R_bh the hand's orientation (the mount: a shift δm and a turn δφ
about the plate's
centre c, in the hand frame; s its side; β the clock's drift, ρ a rolling shutter's readout
time, r the corner's row from the middle, as a fraction of the height). With
F = Σ JᵀJ/σ² + Λ (Λ: a prior's information 1/σ_ν² on the nuisances, 0 on the pose: the
Bayesian bound), the pose's bound is the inverse of the Schur complement
S = F_pp − F_pν F_νν⁻¹ F_νp, θ's is G S⁻¹ Gᵀ (G = ∂θ/∂(w, t)) and d34's is (S⁻¹)_tz. With no
nuisance it is information.py's rigid bound.

Raw pixels, because a lens is centred at the true c: pixels undistorted about the lab's ĉ keep
a decentring (of ∂d/∂x_n (c − ĉ)/f) that no pinhole with a radial residual states, so such a
model's bound is not the data's and its estimate of D is biased.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from clhbvs.frames import skew
from clhbvs.information import (
    _pixel_jacobian,
    inverse_or_inf,
    jacobian_rigid,
    theta_jacobian_rigid,
)
from clhbvs.kinematics import Kinematics

# the nuisance blocks, in the order of φ after the pose, and their sizes
BLOCKS: dict[str, int] = {
    "intrinsics": 4,
    "distortion": 2,
    "joints": 6,
    "clock": 1,
    "mount": 6,  # the tag's mount on the hand: a shift and a turn about its centre, hand frame
    "tag_size": 1,
    "drift": 1,  # the clock's rate error: the offset grows by β t
    "readout": 1,  # a rolling shutter: a corner's row r ∈ [−½, ½] is exposed ρ r later
    "links": 18,  # the arm as built: the origins of joints 2–7 moved, in their parents' frames
}
JOINTS = slice(1, 7)  # the offsets the data can tell from D: joints 2–7
# the link errors the data can tell from D and the mount: joint 1's origin moves the whole arm
# (a camera translation), the flange's and the hand's move the hand (the tag's mount shift)
LINKS = slice(1, 7)


def block_slices(blocks) -> dict[str, slice]:
    """Where each block lies in a ν of these blocks (in this order)."""
    out, at = {}, 0
    for b in blocks:
        out[b] = slice(at, at + BLOCKS[b])
        at += BLOCKS[b]
    return out


def corner_jacobians(kin: Kinematics, P_tag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the corners in {B} (4, 3), their Jacobians ∂X_c/∂q (4, 3, 7)) from the kinematics of
    Q_e and the tag's points P_tag (4, 3): J_c = J_v − [R_tag P_c]× J_w."""
    X = kin.corners(P_tag)
    r = X - kin.bx[:3]  # the corners from Q_e in {B}: ω × r = −[r]× ω
    return X, kin.J_v[:3] - np.array([skew(v) for v in r]) @ kin.J_w


@dataclass(frozen=True)
class Frames:
    """The data of the bound: the corners seen (n, 4, 3) in {B}, their Jacobians in q
    (n, 4, 3, 7), and their velocities (n, 4, 3) (for the clock offset), all from the same
    kinematics (mixed sources, e.g. logged true corners with a model's Jacobians, are not a
    consistent model and hide the joint-1 degeneracy)."""

    corners: np.ndarray
    jacobians: np.ndarray
    velocities: np.ndarray
    mount: np.ndarray | None = None  # (n, 4, 3, 6) ∂X_c/∂(shift, turn) of the mount
    tag_size: np.ndarray | None = None  # (n, 4, 3, 1) ∂X_c/∂s of the plate's side
    times: np.ndarray | None = None  # (n,) the frames' times (s), for the drift
    rows: np.ndarray | None = None  # (n, 4) each corner's sensor row, −½ (top) … ½ (bottom)
    links: np.ndarray | None = None  # (n, 4, 3, 18) ∂X_c/∂ the origins of joints 2–7


def sensor_rows(v: np.ndarray, height: int) -> np.ndarray:
    """Frames.rows of pixels' image rows v (px): from the image's middle, −½ (top) … ½."""
    return np.asarray(v, float) / height - 0.5


def frames_of(arm, q: np.ndarray, qd: np.ndarray, P_tag: np.ndarray) -> Frames:
    """Frames from joint readings q, q̇ (n, 7) through ``arm`` (arm_model.PandaKinematics: its
    ``batch`` kinematics and ``T_hand_tag``) with the tag's points P_tag."""
    T_hand_tag = arm.T_hand_tag
    p, R_bt, J_v, J_w, parents = arm.batch_all(q)
    r = np.einsum("nij,cj->nci", R_bt, P_tag)  # (n, 4, 3) the corners from Q_e in {B}
    X = p[:, None, :] + r
    J = J_v[:, None] + np.cross(J_w.transpose(0, 2, 1)[:, None], r[:, :, None, :]).transpose(
        0, 1, 3, 2
    )  # J_v + ω × r per joint column: = corner_jacobians' J_v − [r]× J_w
    mount, size = tag_blocks(R_bt, P_tag, T_hand_tag)
    R_links = parents[:, LINKS].transpose(0, 2, 1, 3).reshape(len(q), 3, -1)  # (n, 3, 18)
    links = np.broadcast_to(R_links[:, None], (len(q), len(P_tag), 3, R_links.shape[-1]))
    return Frames(X, J, np.einsum("nckj,nj->nck", J, qd), mount, size, links=links)


def tag_blocks(
    R_bt: np.ndarray, P_tag: np.ndarray, T_hand_tag: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(Frames.mount (n, 4, 3, 6), Frames.tag_size (n, 4, 3, 1)) at the tag orientations R_bt
    (n, 3, 3) of a tag P_tag mounted as T_hand_tag."""
    R_ht = T_hand_tag[:3, :3]
    r_h = P_tag @ R_ht.T + T_hand_tag[:3, 3]  # the corners in the hand frame
    side = np.linalg.norm(P_tag[1] - P_tag[0])
    dr_ds = (P_tag / side - [0.5, 0.5, 0.0]) @ R_ht.T  # tag_mount: the plate grows about its centre
    R_bh = R_bt @ R_ht.T  # (n, 3, 3)
    a = r_h - r_h.mean(axis=0)  # from the plate's centre, which the turn keeps (tag_mount)
    minus_skew = -np.array([skew(v) for v in a])  # −[a]×: ∂(exp([φ]×) a)/∂φ
    shift = np.broadcast_to(R_bh[:, None], (len(R_bt), len(r_h), 3, 3))
    turn = np.einsum("nij,cjk->ncik", R_bh, minus_skew)
    mount = np.concatenate([shift, turn], axis=3)
    size = np.einsum("nij,cj->nci", R_bh, dr_ds)[..., None]
    return mount, size


def pose_frames(
    p: np.ndarray,
    R_bt: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    P_tag: np.ndarray,
    T_hand_tag: np.ndarray,
    times: np.ndarray,
) -> Frames:
    """Frames of tag poses without an arm (a planned path: Q_e at p (n, 3), oriented R_bt
    (n, 3, 3), moving at v, w (n, 3)): the corners, their velocities v + ω × r, the mount's
    and size's blocks and the times. No joint Jacobians (NaN): the joints' and links' blocks
    are not for these frames."""
    r = np.einsum("nij,cj->nci", R_bt, P_tag)
    velocities = v[:, None, :] + np.cross(w[:, None, :], r)
    mount, size = tag_blocks(R_bt, P_tag, T_hand_tag)
    jac = np.full((len(p), len(P_tag), 3, 7), np.nan)
    return Frames(p[:, None, :] + r, jac, velocities, mount, size, times=times)


def lens(x: np.ndarray, y: np.ndarray, dist) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_d, y_d, ∂(x_d, y_d)/∂(x, y) (N, 2, 2)) of Brown–Conrady ``dist`` = (k1, k2, p1, p2,
    k3) (camera.distort's model) at normalised points (x, y)."""
    k1, k2, p1, p2, k3 = (float(v) for v in dist)
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    s2 = 2.0 * (k1 + r2 * (2.0 * k2 + 3.0 * r2 * k3))  # ∂radial/∂x = s2 x, ∂/∂y = s2 y
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    cross = s2 * x * y + 2.0 * p1 * x + 2.0 * p2 * y
    J = np.empty((len(x), 2, 2))
    J[:, 0, 0] = radial + s2 * x * x + 2.0 * p1 * y + 6.0 * p2 * x
    J[:, 0, 1] = J[:, 1, 0] = cross
    J[:, 1, 1] = radial + s2 * y * y + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, J


def pixel_jacobian(
    K: np.ndarray, D: np.ndarray, frames: Frames, nuisances: tuple[str, ...], dist=None
):
    """∂p/∂φ (n·4·2, 6 + Σ sizes) over the pose (w, t) and the ``nuisances`` blocks: of the
    pinhole's pixels, or with ``dist`` (Brown–Conrady, 5) of the raw pixels the lens forms at
    K (camera.distort; k1, k2 the distortion block's)."""
    P = frames.corners.reshape(-1, 3)
    R = D[:, :3]
    Xc = P @ R.T + D[:, 3]
    x, y = Xc[:, 0] / Xc[:, 2], Xc[:, 1] / Xc[:, 2]
    if dist is None or not any(dist):
        A = _pixel_jacobian(K, Xc)  # (N, 2, 3)
        cols, xd, yd = [jacobian_rigid(K, D, P)], x, y
    else:  # ∂p/∂X_c = K₂ ∂x_d/∂x_n ∂x_n/∂X_c
        xd, yd, L = lens(x, y, dist)
        N = np.zeros((len(P), 2, 3))
        N[:, 0, 0] = N[:, 1, 1] = 1.0 / Xc[:, 2]
        N[:, 0, 2], N[:, 1, 2] = -x / Xc[:, 2], -y / Xc[:, 2]
        A = K[:2, :2] @ L @ N
        cols = [jacobian_rigid(K, D, P, A)]
    for name in nuisances:
        if name == "intrinsics":
            J = np.zeros((len(P), 2, 4))
            J[:, 0, 0], J[:, 1, 1], J[:, 0, 2], J[:, 1, 3] = xd, yd, 1.0, 1.0
        elif name == "distortion":
            r2 = x**2 + y**2
            xy = np.stack([x, y], axis=1) @ K[:2, :2].T  # (N, 2)
            J = np.stack([xy * r2[:, None], xy * (r2**2)[:, None]], axis=2)
        elif name == "joints":
            J = A @ (R @ frames.jacobians[..., JOINTS].reshape(-1, 3, 6))
        elif name == "clock":
            J = A @ (R @ frames.velocities.reshape(-1, 3, 1))
        elif name == "drift" and frames.times is not None:
            V = frames.velocities * frames.times[:, None, None]
            J = A @ (R @ V.reshape(-1, 3, 1))
        elif name == "readout" and frames.rows is not None:
            V = frames.velocities * frames.rows[:, :, None]
            J = A @ (R @ V.reshape(-1, 3, 1))
        elif name in ("mount", "tag_size", "links") and getattr(frames, name) is not None:
            block = getattr(frames, name)
            J = A @ (R @ block.reshape(-1, 3, block.shape[-1]))
        else:
            known = name in BLOCKS
            why = "these frames carry no Jacobian for it" if known else "not one of"
            raise ValueError(f"nuisance {name!r}: {why} {'' if known else ', '.join(BLOCKS)}")
        cols.append(J)
    return np.concatenate(cols, axis=2).reshape(-1, 6 + sum(BLOCKS[n] for n in nuisances))


def pose_bound(
    K: np.ndarray,
    D: np.ndarray,
    frames: Frames,
    sigma_px: float,
    nuisances: tuple[str, ...] = (),
    prior_std: dict[str, np.ndarray] | None = None,
    dist=None,
) -> np.ndarray:
    """The bound on Cov(w, t) (6, 6): the inverse of the Schur complement of the nuisances in
    the full information. ``prior_std`` (per block, its parameters' prior std) adds the
    prior's information (the Bayesian bound); a std of 0 makes that parameter known, ∞ leaves
    it without a prior. ``dist``: of the raw pixels of this lens (pixel_jacobian)."""
    F, _ = information(K, D, frames, sigma_px, nuisances, prior_std, dist)
    return schur_bound(F)


def schur_bound(F: np.ndarray) -> np.ndarray:
    """``pose_bound`` from the information F over (w, t, ν) (prior's included)."""
    S = F[:6, :6]
    if len(F) > 6:  # F_νν's null directions (no data, no prior) move no pixel, so no pose: pinv
        d = np.sqrt(np.diag(F[6:, 6:]))
        d[d == 0.0] = 1.0
        scale = np.outer(d, d)  # to unit diagonal: the nuisances' units differ by orders
        S = S - F[:6, 6:] @ (np.linalg.pinv(F[6:, 6:] / scale, hermitian=True) / scale) @ F[6:, :6]
    return inverse_or_inf(S)


def information(
    K: np.ndarray,
    D: np.ndarray,
    frames: Frames,
    sigma_px: float,
    nuisances: tuple[str, ...] = (),
    prior_std: dict[str, np.ndarray] | None = None,
    dist=None,
) -> tuple[np.ndarray, np.ndarray]:
    """(the information of φ = (w, t, ν) with the prior's, over the parameters kept; the mask
    of those over φ: a prior std of 0 makes a parameter known, and it is left out)."""
    J = pixel_jacobian(K, D, frames, nuisances, dist)
    return with_prior(J.T @ J / sigma_px**2, nuisances, prior_std)


def with_prior(
    F_data: np.ndarray, nuisances: tuple[str, ...], prior_std: dict[str, np.ndarray] | None
) -> tuple[np.ndarray, np.ndarray]:
    """``information``'s result from the data's information F_data = Σ JᵀJ/σ² over
    (w, t, ``nuisances``)."""
    std = np.concatenate(
        [np.full(6, np.inf)]
        + [
            np.broadcast_to(np.asarray((prior_std or {}).get(n, np.inf), float), (BLOCKS[n],))
            for n in nuisances
        ]
    )
    keep = std > 0.0
    return F_data[np.ix_(keep, keep)] + np.diag(1.0 / std[keep] ** 2), keep


def of_blocks(F: np.ndarray, blocks: tuple[str, ...], nuisances: tuple[str, ...]) -> np.ndarray:
    """The part of an information F over (w, t, ``blocks``) that is over (w, t, ``nuisances``)
    (some of the blocks, in the order given): JᵀJ's entries depend on their two columns only."""
    at = block_slices(blocks)
    idx = np.concatenate(
        [np.arange(6)] + [6 + np.arange(at[b].start, at[b].stop) for b in nuisances]
    )
    return F[np.ix_(idx, idx)]


def nuisance_std(
    K: np.ndarray,
    D: np.ndarray,
    frames: Frames,
    sigma_px: float,
    nuisances: tuple[str, ...],
    prior_std: dict[str, np.ndarray] | None = None,
    dist=None,
) -> np.ndarray:
    """The bound on each nuisance's std (its marginal: √ of the diagonal of F⁻¹), in the order
    of ``nuisances``' blocks; 0 where a prior std of 0 makes it known."""
    return marginal_std(*information(K, D, frames, sigma_px, nuisances, prior_std, dist))


def marginal_std(F: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``nuisance_std`` from ``with_prior``'s (F, keep)."""
    out = np.zeros(len(keep))
    out[keep] = np.sqrt(np.diag(inverse_or_inf(F)))
    return out[6:]


def theta_d34_bound(C_pose: np.ndarray, D: np.ndarray) -> tuple[float, float]:
    """(√tr Cov(θ)/‖θ‖, std of d34 (m)) from the pose's bound (d34 = t_z, estimated); ∞ for
    an infinite bound."""
    if not np.isfinite(C_pose).all():
        return np.inf, np.inf
    G = theta_jacobian_rigid(D)
    C = G @ C_pose @ G.T
    theta = np.asarray(D, float).reshape(-1)[:11]
    return float(np.sqrt(np.trace(C)) / np.linalg.norm(theta)), float(np.sqrt(C_pose[5, 5]))
