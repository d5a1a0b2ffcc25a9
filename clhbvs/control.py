"""The HBVS kinematics (20)–(22), the control law (25) and Properties 2–3, (27)–(28).

Shapes: J_v (4, n) homogeneous translational Jacobian of Q_e (last row 0), J_w (3, n),
D (3, 4), p (2,) pixel of Q_e, e_v, e_w (3,).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator

from clhbvs.frames import L_omega
from clhbvs.lapack import eigh
from clhbvs.options import Options, PosFloat, Vec3


class ControllerConfig(Options):
    """Gains of the HBVS law (24)–(25) (Sec. IV's values by default)."""

    Kp: Vec3 = Field(
        [4e-5, 4e-5, 0.2], description="K_p of (25), diagonal (the paper's 4e-5, 4e-5, 0.2)"
    )
    Komega: Vec3 = Field([0.2, 0.2, 0.2], description="K_ω of (25), diagonal")
    lambda_v: PosFloat = Field(2.0, description="λ_v of (24) (1/s)")
    lambda_omega: PosFloat = Field(2.0, description="λ_ω of (24) (1/s)")
    joint_centering_rad_s: Annotated[float, Field(ge=0.0, le=2.0, allow_inf_nan=False)] = Field(
        0.0,
        description="not in the paper: null-space pull of the joints towards mid-range, this "
        "speed at a limit (rad/s); 0: the paper, whose null space is free and where the "
        'servo\'s joints drift (docs/information-limit.md, "Joint centering")',
    )

    feature_filter_s: Annotated[float, Field(ge=0.0, le=60.0, allow_inf_nan=False)] = Field(
        0.0,
        description="not in the paper: the law's features are the learnt model's prediction "
        "from the joint reading plus the measured-minus-predicted residual low-passed with this "
        "time constant (s), a complementary filter, and its reference image the model's "
        "prediction at the planned reference pose (docs/noise-floor.md); 0: "
        "the measured pixels and reference image, the paper",
    )
    feature_filter_from: Literal["frozen", "start"] = Field(
        "frozen",
        description="when the law takes the filtered features (feature_filter_s > 0): frozen, "
        "once the learning window froze (the paper's gradient law learns as without the "
        "filter); start, from the first tick (for a kind whose model is good within seconds, "
        "ml: no tracking transient when the window freezes)",
    )

    @field_validator("Kp", "Komega")
    @classmethod
    def _positive(cls, v: list[float]) -> list[float]:
        if min(v) <= 0:
            raise ValueError("gains must be positive definite (every diagonal entry > 0)")
        return v


def A_e(K: np.ndarray, D: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(20): A_e(p) = K D − p0 d3ᵀ with p0 = [u, v, 0]  (3, 4)."""
    A = K @ D
    A[0] -= p[0] * D[2]
    A[1] -= p[1] * D[2]
    return A


def Q_matrix(K: np.ndarray, D: np.ndarray, p: np.ndarray, e_v: np.ndarray) -> np.ndarray:
    """(22): Q(p, e_v) = A_e(p) + ½ e_v d3ᵀ = K D − (p0 − ½ e_v) d3ᵀ  (3, 4)."""
    eta = np.array([p[0] - 0.5 * e_v[0], p[1] - 0.5 * e_v[1], -0.5 * e_v[2]])
    return K @ D - np.outer(eta, D[2])


def J_p(
    K: np.ndarray,
    D: np.ndarray,
    p: np.ndarray,
    e_v: np.ndarray,
    vartheta: np.ndarray,
    J_v: np.ndarray,
    J_w: np.ndarray,
) -> np.ndarray:
    """(22): J_p = [Q J_v; L_ω R_cam_base J_ω]  (6, n)."""
    return np.vstack([Q_matrix(K, D, p, e_v) @ J_v, L_omega(vartheta) @ D[:, :3] @ J_w])


def damped_pinv(
    J: np.ndarray, eps: float = 0.02, lam_max: float = 0.05
) -> tuple[np.ndarray, np.ndarray]:
    """Robust pseudo-inverse: SVD with damping that grows only as σ_min falls below ``eps``.

    J⁺ = V diag(σ/(σ² + λ²)) Uᵀ,  λ² = (1 − (σ_min/eps)²) lam_max² when σ_min < eps, else 0.
    Returns (J⁺, singular values).
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    lam2 = _damping(float(s[-1]), eps, lam_max)
    return Vt.T @ ((s / (s * s + lam2))[:, None] * U.T), s


def damped_solve(
    J: np.ndarray, r: np.ndarray, eps: float = 0.02, lam_max: float = 0.05
) -> tuple[np.ndarray, np.ndarray]:
    """damped_pinv(J)[0] @ r for a wide J (m ≤ n) without forming the pseudo-inverse, through
    J Jᵀ = U diag(σ²) Uᵀ: V diag(σ/(σ² + λ²)) Uᵀ r = Jᵀ U diag(1/(σ² + λ²)) Uᵀ r.
    Returns (J⁺ r, σ descending; σ below ≈ 1e-8 σ_max come out ≈ 1e-8 σ_max, not 0)."""
    s2, U = eigh(J @ J.T)  # ascending
    s = np.sqrt(np.maximum(s2[::-1], 0.0))
    lam2 = _damping(float(s[-1]), eps, lam_max)
    return J.T @ (U @ ((U.T @ r) / (np.maximum(s2, 0.0) + lam2))), s


def _damping(smin: float, eps: float, lam_max: float) -> float:
    """λ² of damped_pinv: 0 while σ_min ≥ eps, rising to lam_max² as σ_min → 0."""
    return (1.0 - (smin / eps) ** 2) * lam_max**2 if smin < eps else 0.0


def Y1(
    K: np.ndarray,
    p: np.ndarray,
    e_v: np.ndarray,
    J_v: np.ndarray,
    J_w: np.ndarray,
    eta1: np.ndarray,
    eta2: np.ndarray,
) -> np.ndarray:
    """Property 2, (27): Y1 = [Φ_r1 η2 − Φ_y1 η1, …]  (11, n).

    Φ_yi = Φ(p0 − e_v/2, J_vi), Φ_ri = B([J_ωi; 0]) (NOTES.md: J_ω, not J_v), so that
    Y1ᵀ θ = J_vᵀ Qᵀ η1 + J_ωᵀ R_cam_baseᵀ η2.
    """
    eta = np.array([p[0], p[1], 0.0]) - 0.5 * e_v
    # Φ_yi η1 = B(J_vi) c with c = k (ηᵀ η1) − Kᵀ η1
    c = -K.T @ eta1
    c[2] += eta @ eta1
    n = J_v.shape[1]
    out = np.empty((11, n))
    out[0:3] = J_w * eta2[0] - J_v[0:3] * c[0]
    out[3] = -J_v[3] * c[0]
    out[4:7] = J_w * eta2[1] - J_v[0:3] * c[1]
    out[7] = -J_v[3] * c[1]
    out[8:11] = J_w * eta2[2] - J_v[0:3] * c[2]
    return out


def Y1_times_qdot(
    K: np.ndarray,
    p: np.ndarray,
    e_v: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    eta1: np.ndarray,
    eta2: np.ndarray,
) -> np.ndarray:
    """Y1 q̇ of (34) without forming Y1: with v = J_v q̇ (4,) and ω = J_ω q̇ (3,), block k of
    Y1 q̇ is [ω; 0] η2_k − v c_k (the last block keeps 3 rows), c as in Y1.  (11,)
    K must be an intrinsic matrix (upper triangular, last row [0, 0, 1])."""
    # plain floats: a dozen numpy calls on 3-vectors cost more than the arithmetic
    (k00, k01, k02), (_, k11, k12), _ = K.tolist()
    n0, n1, n2 = eta1.tolist()
    g0, g1, g2 = eta2.tolist()
    e0, e1, e2 = e_v.tolist()
    v0, v1, v2, v3 = v.tolist()
    w0, w1, w2 = w.tolist()
    c0 = -k00 * n0  # c = k (ηᵀη1) − Kᵀη1 with K upper triangular
    c1 = -k01 * n0 - k11 * n1
    c2 = (p[0] - 0.5 * e0) * n0 + (p[1] - 0.5 * e1) * n1 - 0.5 * e2 * n2
    c2 -= k02 * n0 + k12 * n1 + n2
    return np.array(
        [
            w0 * g0 - v0 * c0,
            w1 * g0 - v1 * c0,
            w2 * g0 - v2 * c0,
            -v3 * c0,
            w0 * g1 - v0 * c1,
            w1 * g1 - v1 * c1,
            w2 * g1 - v2 * c1,
            -v3 * c1,
            w0 * g2 - v0 * c2,
            w1 * g2 - v1 * c2,
            w2 * g2 - v2 * c2,
        ]
    )


def Y2_times(bx: np.ndarray, eta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Y2(q, η) x = B(bx) k (ηᵀx) without forming Y2.  (11,)"""
    out = np.zeros(11)
    out[8:11] = bx[:3] * float(eta @ x)
    return out


def Y2(bx: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """Property 3, (28): Y2(q, η) = B(bx) k ηᵀ  (11, 3), so ẑ η = Y2ᵀ θ̂ + d34 η."""
    out = np.zeros((11, 3))
    out[8:11] = np.outer(bx[:3], eta)
    return out


@dataclass(frozen=True)
class Gains:
    Kp: np.ndarray  # (3,) diagonal of K_p
    Kw: np.ndarray  # (3,) diagonal of K_ω
    lambda_v: float
    lambda_w: float

    @classmethod
    def of(cls, c: ControllerConfig) -> Gains:
        return cls(np.array(c.Kp), np.array(c.Komega), c.lambda_v, c.lambda_omega)


@dataclass(slots=True)
class LawOutput:
    qdot_c: np.ndarray  # (n,)
    eta1: np.ndarray  # K_p e_v
    eta2: np.ndarray  # L_ωᵀ K_ω e_ω
    pdot_er: np.ndarray  # (24)
    z_hat: float
    cond: float  # condition number of the row-scaled Ĵ_p
    p: np.ndarray  # (2,) Q_e's pixel the law was given


def hbvs_law(
    K: np.ndarray,
    D_hat: np.ndarray,
    gains: Gains,
    p: np.ndarray,
    bx: np.ndarray,
    J_v: np.ndarray,
    J_w: np.ndarray,
    e_v: np.ndarray,
    e_w: np.ndarray,
    vartheta: np.ndarray,
    pdot_ed: np.ndarray,
    varthetadot_d: np.ndarray,
    null_qdot: np.ndarray | None = None,
) -> LawOutput:
    """(24)–(25): q̇_c = Ĵ_p⁺ [ẑ ṗ_er; ϑ̇_r] − J_vᵀ Q̂ᵀ K_p e_v − J_ωᵀ R̂ᵀ L_ωᵀ K_ω e_ω,
    plus (I − Ĵ_p⁺Ĵ_p) ψ when a secondary joint motion ψ = ``null_qdot`` is given (not in the
    paper): Ĵ_p q̇ is unchanged, and (34)'s gradient terms read the measured q̇, so the
    Lyapunov argument holds for any bounded ψ."""
    pdot_er = pdot_ed - gains.lambda_v * e_v  # (24)
    varthetadot_r = varthetadot_d - gains.lambda_w * e_w
    z_hat = float(D_hat[2] @ bx)  # (7) with θ̂
    Lw = L_omega(vartheta)
    Qh = Q_matrix(K, D_hat, p, e_v)
    R_hat = D_hat[:, :3]
    # The pseudo-inverse of a full-row-rank J_p does not depend on row scaling; scaling the pixel
    # rows by 1/f only makes the damping threshold dimensionless: J_p⁺ r = J_s⁺ (S r), J_s = S J_p.
    Js = np.empty((6, J_w.shape[1]))
    Js[:3] = Qh @ J_v
    Js[3:] = (Lw @ R_hat) @ J_w
    r = np.empty(6)
    r[:3] = z_hat * pdot_er
    r[3:] = varthetadot_r
    fx, fy = 1.0 / float(K[0, 0]), 1.0 / float(K[1, 1])
    Js[0] *= fx
    Js[1] *= fy
    r[0] *= fx
    r[1] *= fy
    if null_qdot is None:
        feedforward, s = damped_solve(Js, r)
    else:  # Ĵ⁺r + (I − Ĵ⁺Ĵ)ψ = ψ + Ĵ⁺(r − Ĵψ): one solve
        feedforward, s = damped_solve(Js, r - Js @ null_qdot)
        feedforward += null_qdot
    eta1 = gains.Kp * e_v
    eta2 = Lw.T @ (gains.Kw * e_w)
    qdot_c = feedforward - J_v.T @ (Qh.T @ eta1) - J_w.T @ (R_hat.T @ eta2)
    return LawOutput(qdot_c, eta1, eta2, pdot_er, z_hat, float(s[0] / max(s[-1], 1e-300)), p)
