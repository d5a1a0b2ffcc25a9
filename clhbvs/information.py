"""How much the data say about θ: the Fisher information and the Cramér–Rao bound.

Pixels are p = π(K D x̄) + n with white Gaussian n of std σ per coordinate, so the Fisher
information of parameters φ is F = Σ_k J_kᵀ J_k / σ², J_k = ∂p_k/∂φ, and any unbiased estimate
has Cov ⪰ F⁻¹ (the bound on θ is G F⁻¹ Gᵀ with G = ∂θ/∂φ). Two models of D:

- ``dlt``: the paper's θ, 11 free entries of D with d34 given (Property 1, (9)–(11));
- ``rigid``: D = [R t] with R ∈ SO(3) (the intrinsics are calibrated, so the left block of D is
  a rotation): 6 parameters, δR = exp([w]×) R, t + δt; with ``d34`` given, 5 (t_z fixed).

The bound is reported relative to ‖θ‖: √trace(Cov_θ)/‖θ‖ (``theta_crlb_rel``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np


def _pixel_jacobian(K: np.ndarray, Xc: np.ndarray) -> np.ndarray:
    """∂p/∂X_c of the pinhole (7) at camera-frame points Xc (N, 3) → (N, 2, 3)."""
    z = Xc[:, 2]
    p = (Xc @ K.T)[:, :2] / z[:, None]
    A = np.broadcast_to(K[:2, :], (len(Xc), 2, 3)).copy()
    A[:, :, 2] -= p
    return A / z[:, None, None]


def jacobian_dlt(K: np.ndarray, D: np.ndarray, P_base: np.ndarray) -> np.ndarray:
    """∂p/∂θ (N, 2, 11) of base-frame points P_base (N, 3), d34 fixed."""
    n = len(P_base)
    xb = np.c_[P_base, np.ones(n)]
    A = _pixel_jacobian(K, xb @ D.T)
    out = np.empty((n, 2, 11))
    out[:, :, 0:4] = A[:, :, 0:1] * xb[:, None, :]
    out[:, :, 4:8] = A[:, :, 1:2] * xb[:, None, :]
    out[:, :, 8:11] = A[:, :, 2:3] * xb[:, None, :3]
    return out


def jacobian_rigid(
    K: np.ndarray, D: np.ndarray, P_base: np.ndarray, A: np.ndarray | None = None
) -> np.ndarray:
    """∂p/∂(w, t) (N, 2, 6) for δR = exp([w]×) R, t + δt; ``A`` = ∂p/∂X_c (N, 2, 3) of
    another projection (a lens's), else the pinhole's."""
    r = P_base @ D[:, :3].T  # R x
    A = _pixel_jacobian(K, r + D[:, 3]) if A is None else A
    skew = np.zeros((len(r), 3, 3))  # ∂(exp([w]×) R x)/∂w = −[R x]×
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = r[:, 2], -r[:, 1], r[:, 0]
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = -r[:, 2], r[:, 1], -r[:, 0]
    return np.concatenate([A @ skew, A], axis=2)


def theta_jacobian_rigid(D: np.ndarray) -> np.ndarray:
    """G = ∂θ/∂(w, t) (11, 6) of θ = the first 11 entries of D = [exp([w]×) R, t + δt]."""
    R = D[:, :3]
    G = np.zeros((12, 6))
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1.0
        dD = np.zeros((3, 4))
        dD[:, :3] = np.cross(e, R.T).T  # [e]× R, column by column
        G[:, i] = dD.reshape(-1)
        dD = np.zeros((3, 4))
        dD[i, 3] = 1.0
        G[:, 3 + i] = dD.reshape(-1)
    return G[:11]


Model = Literal["dlt", "rigid"]


@dataclass(frozen=True)
class DataModel:
    """What an estimator is given: which points' pixels (Q_e only, or the tag's four corners),
    over which ticks (the learning window until Ψ_e freezes, or every measured tick), and which
    parameterisation of D it estimates (d34 given or estimated)."""

    points: Literal["qe", "tag"] = "qe"
    window: Literal["learning", "all"] = "learning"
    model: Model = "dlt"
    d34_given: bool = True


PAPER_DATA = DataModel()  # (34): Q_e's pixels inside the learning window, θ with d34 given


def fisher_information(
    K: np.ndarray, D: np.ndarray, P_base: np.ndarray, sigma_px: float, model: Model
) -> np.ndarray:
    """F = Σ JᵀJ / σ² over the points P_base (N, 3): (11, 11) for dlt, (6, 6) for rigid."""
    J = jacobian_dlt(K, D, P_base) if model == "dlt" else jacobian_rigid(K, D, P_base)
    J = J.reshape(-1, J.shape[2])
    return (J.T @ J) / sigma_px**2


def theta_covariance_bound(F: np.ndarray, D: np.ndarray, data: DataModel) -> np.ndarray:
    """The Cramér–Rao bound on Cov(θ̂) (11, 11) from the information F of ``data.model``."""
    if data.model == "dlt":
        return inverse_or_inf(F)
    G = theta_jacobian_rigid(D)
    if data.d34_given:  # t_z is known: drop it
        F, G = F[:5, :5], G[:, :5]
    return G @ inverse_or_inf(F) @ G.T


def singular(F: np.ndarray) -> bool:
    """Whether the information F (symmetric) is rank-deficient: too few frames. Scaled to unit
    diagonal first (its parameters' units differ by orders: pixels, radians, ppm), then numpy's
    rank tolerance (the largest eigenvalue × size × ε). Not inv's LinAlgError, which sees only an
    exact zero pivot and so depends on the CPU's rounding."""
    diag = np.diag(F)
    if not (diag > 0.0).all() or not np.isfinite(diag).all():  # (a Schur complement's: ≤ 0)
        return True
    d = np.sqrt(diag)
    return bool(np.linalg.matrix_rank(F / np.outer(d, d), hermitian=True) < len(F))


def inverse_or_inf(F: np.ndarray) -> np.ndarray:
    """F⁻¹, or every entry ∞ where F is singular (too few frames: no finite bound)."""
    if singular(F):
        return np.full(F.shape, np.inf)
    try:
        return np.linalg.inv(F)
    except np.linalg.LinAlgError:
        return np.full(F.shape, np.inf)


def theta_crlb_rel(
    K: np.ndarray, D: np.ndarray, P_base: np.ndarray, sigma_px: float, data: DataModel
) -> float:
    """√trace(CRLB)/‖θ‖ for the points P_base (N, 3) the estimator was given."""
    F = fisher_information(K, D, P_base, sigma_px, data.model)
    C = theta_covariance_bound(F, D, data)
    theta = np.asarray(D, float).reshape(-1)[:11]
    tr = float(np.trace(C))
    if not tr > 0.0:  # too few frames to fix the pose: F singular, no finite bound
        return float("inf")
    return float(np.sqrt(tr) / np.linalg.norm(theta))


def d34_crlb(
    K: np.ndarray, D: np.ndarray, P_base: np.ndarray, sigma_px: float, data: DataModel
) -> float | None:
    """The Cramér–Rao bound on the standard deviation of d34 (= t_z, m) for an estimator that
    estimates it (rigid model, d34 not given); None for one that is given it."""
    if data.model != "rigid" or data.d34_given:
        return None
    F = fisher_information(K, D, P_base, sigma_px, "rigid")
    return float(np.sqrt(inverse_or_inf(F)[5, 5]))
