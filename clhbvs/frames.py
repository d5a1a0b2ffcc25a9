"""SO(3) helpers: skew, angle-axis (rotation vectors), Jacobians of the exponential map, L_ω.

Frame convention (used everywhere in clhbvs):

* ``R_a_b`` / ``T_a_b`` maps coordinates expressed in frame *b* into frame *a*:
  ``p_a = R_a_b @ p_b + t_a_b``. Neighbouring subscripts cancel:
  ``T_cam_ee = T_cam_base @ T_base_ee``.
* Frames: ``base`` = the robot base {B}; ``cam`` = the camera {C} in the *vision* convention
  (x right, y down, z forward along the optical axis); ``tag`` = the end-effector frame {E},
  whose origin is the feature point Q_e = Q_1 and whose z axis is the tag's outward normal.
* The paper's extrinsic matrix is ``D = [R_cam_base, t_cam_base]`` (3×4).
* Points are ``p_base`` (3,), stacks ``P_base`` (N, 3); homogeneous points carry a trailing 1.
* Rotation vectors ``ϑ = μ φ`` with φ ∈ [0, π] (eqs. (14)–(15)).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_gufuncs: Any
try:  # numpy.linalg's own LAPACK gufuncs (what np.linalg.svd calls)
    from numpy.linalg import _umath_linalg as _gufuncs
except ImportError:  # pragma: no cover - another NumPy layout
    _gufuncs = None

_EPS = 1e-9


def skew(v: np.ndarray) -> np.ndarray:
    """[v]× such that skew(a) @ b = a × b.  v: (3,) → (3, 3)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def cross3(a, b) -> np.ndarray:
    """a × b for 3-vectors (np.cross costs ≈ 20× more on such small inputs)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def rotvec_to_matrix(rv: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: exp([rv]×).  rv: (3,) → (3, 3)."""
    phi = float(np.linalg.norm(rv))
    S = skew(rv)
    if phi < 1e-6:  # second-order Taylor expansion
        return np.eye(3) + S + 0.5 * S @ S
    return np.eye(3) + (np.sin(phi) / phi) * S + ((1.0 - np.cos(phi)) / phi**2) * S @ S


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Angle-axis ϑ = μφ of a rotation matrix, eqs. (14)–(15).  R: (3, 3) → (3,).

    Numerically robust near φ = 0 (first-order) and φ = π (axis from the symmetric part).
    """
    r = R.tolist()
    cos_phi = min(1.0, max(-1.0, 0.5 * (r[0][0] + r[1][1] + r[2][2] - 1.0)))
    phi = math.acos(cos_phi)
    wx, wy, wz = (
        0.5 * (r[2][1] - r[1][2]),
        0.5 * (r[0][2] - r[2][0]),
        0.5 * (r[1][0] - r[0][1]),
    )  # sin φ · μ
    if phi < 1e-6:
        return np.array([wx, wy, wz])  # sin φ ≈ φ
    if phi < np.pi - 1e-4:
        f = phi / math.sin(phi)  # (15): [μ]× = (R − Rᵀ) / (2 sin φ)
        return np.array([wx * f, wy * f, wz * f])
    w = np.array([wx, wy, wz])
    # near π: R ≈ 2μμᵀ − I, take the largest column of (R + I)/2 for the axis
    M = 0.5 * (R + np.eye(3))
    k = int(np.argmax(np.diag(M)))
    mu = M[:, k] / np.sqrt(max(M[k, k], _EPS))
    if np.dot(mu, w) < 0:
        mu = -mu
    return mu / np.linalg.norm(mu) * phi


def _sinc(x: float) -> float:
    return 1.0 if abs(x) < 1e-12 else math.sin(x) / x


def L_omega(rv: np.ndarray) -> np.ndarray:
    """L_ω(ϑ) of (16): ϑ̇ = L_ω ω for dR/dt = [ω]× R (the inverse left Jacobian of SO(3)).

    L_ω = I − (φ/2)[μ]× + (1 − sinc(φ)/sinc²(φ/2)) [μ]×².   rv: (3,) → (3, 3)
    """
    x, y, z = float(rv[0]), float(rv[1]), float(rv[2])
    phi = math.sqrt(x * x + y * y + z * z)
    if phi < 1e-9:
        return np.eye(3) - 0.5 * skew(rv)
    c = (1.0 - _sinc(phi) / _sinc(0.5 * phi) ** 2) / (phi * phi)  # on [ϑ]×² = φ² [μ]×²
    h = -0.5
    return np.array(
        [  # I + h [ϑ]× + c [ϑ]×²
            [1.0 - c * (y * y + z * z), -h * z + c * x * y, h * y + c * x * z],
            [h * z + c * x * y, 1.0 - c * (x * x + z * z), -h * x + c * y * z],
            [-h * y + c * x * z, h * x + c * y * z, 1.0 - c * (x * x + y * y)],
        ]
    )


def left_jacobian(rv: np.ndarray) -> np.ndarray:
    """Left Jacobian J_l of SO(3): ω = J_l(ϑ) ϑ̇ for R = exp([ϑ]×), dR/dt = [ω]× R.

    J_l = I + (1 − cos φ)/φ² [ϑ]× + (φ − sin φ)/φ³ [ϑ]×²  (the inverse of L_ω).  rv: (3,) → (3, 3)
    """
    phi = float(np.linalg.norm(rv))
    S = skew(rv)
    if phi < 1e-6:
        return np.eye(3) + 0.5 * S + S @ S / 6.0
    return np.eye(3) + ((1.0 - np.cos(phi)) / phi**2) * S + ((phi - np.sin(phi)) / phi**3) * S @ S


def svd(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.linalg.svd(a)`` of a real float64 matrix (full matrices): (U, s, Vt), without its
    wrapper (its checks and errstate cost more than the routine at 3 × 3; the same routine, the
    same bits); a non-finite result goes through numpy's wrapper, which decides whether it is a
    LinAlgError."""
    if _gufuncs is None:
        return np.linalg.svd(a)
    U, s, Vt = _gufuncs.svd_f(a, signature="d->ddd")
    if not np.isfinite(s).all():
        return np.linalg.svd(a)
    return U, s, Vt


def project_to_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (orthogonal Procrustes, det = +1).  M: (3, 3) → (3, 3)."""
    U, _, Vt = svd(M)
    R = U @ Vt
    if np.dot(R[0], cross3(R[1], R[2])) < 0:  # det −1: flip the least significant axis
        U[:, 2] = -U[:, 2]
        R = U @ Vt
    return R


def quat_xyzw_to_matrix(q) -> np.ndarray:
    """pybullet's (x, y, z, w) quaternion → rotation matrix (3, 3)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Rotation matrix → unit quaternion (x, y, z, w), w ≥ 0 (Shepperd's method)."""
    M = R.tolist() if isinstance(R, np.ndarray) else [list(r) for r in R]  # floats: 3× cheaper
    tr = M[0][0] + M[1][1] + M[2][2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(M[2][1] - M[1][2]) / s, (M[0][2] - M[2][0]) / s, (M[1][0] - M[0][1]) / s, 0.25 * s]
    else:
        d = [M[0][0], M[1][1], M[2][2]]
        i = d.index(max(d))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + M[i][i] - M[j][j] - M[k][k], 1e-300))
        q = [0.0, 0.0, 0.0, (M[k][j] - M[j][k]) / s]
        q[i], q[j], q[k] = 0.25 * s, (M[j][i] + M[i][j]) / s, (M[k][i] + M[i][k]) / s
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    n = n if q[3] >= 0 else -n
    return np.array([q[0] / n, q[1] / n, q[2] / n, q[3] / n])


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = R_z(yaw) R_y(pitch) R_x(roll)."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (np.cos, np.sin))
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


# ---- many at once: the same IEEE operations as the one-at-a-time functions above, bit for bit
# (numpy's stacked matmul calls the same BLAS routine per matrix; x**2 of a float is C's pow,
# which numpy's array power replaces by x·x, so it is taken element by element)


def pow2(x: np.ndarray) -> np.ndarray:
    """x**2 as a Python float computes it (C's pow), element by element."""
    return np.array([math.pow(v, 2.0) for v in x.tolist()]).reshape(x.shape)


def skew_many(v: np.ndarray) -> np.ndarray:
    """skew of each row.  v: (n, 3) → (n, 3, 3)."""
    S = np.zeros((len(v), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    S[:, 1, 0], S[:, 2, 0], S[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return S


def _rodrigues_many(rv: np.ndarray, small, first, second) -> np.ndarray:
    """I + a(φ)[ϑ]× + b(φ)[ϑ]×² for each row, the small-angle series where φ < 1e-6."""
    phi = np.sqrt((rv * rv).sum(axis=1))  # np.linalg.norm's own sum of 3 squares
    S = skew_many(rv)
    out = np.empty_like(S)
    lo = phi < 1e-6
    if lo.any():
        out[lo] = small(S[lo])
    hi = ~lo
    if hi.any():
        p, Sh = phi[hi], S[hi]
        out[hi] = np.eye(3) + first(p)[:, None, None] * Sh + (second(p)[:, None, None] * Sh) @ Sh
    return out


def rotvec_to_matrix_many(rv: np.ndarray) -> np.ndarray:
    """rotvec_to_matrix of each row.  rv: (n, 3) → (n, 3, 3)."""
    return _rodrigues_many(
        rv,
        lambda S: np.eye(3) + S + (0.5 * S) @ S,
        lambda p: np.sin(p) / p,
        lambda p: (1.0 - np.cos(p)) / pow2(p),
    )


def left_jacobian_many(rv: np.ndarray) -> np.ndarray:
    """left_jacobian of each row.  rv: (n, 3) → (n, 3, 3)."""
    return _rodrigues_many(
        rv,
        lambda S: np.eye(3) + 0.5 * S + (S @ S) / 6.0,
        lambda p: (1.0 - np.cos(p)) / pow2(p),
        lambda p: (p - np.sin(p)) / np.power(p, 3.0),
    )


def matvec_many(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    """M @ x for each row x (M one matrix or a stack): the product a (3, 3) @ (3,) computes."""
    return np.matmul(M, x[:, :, None])[:, :, 0]
