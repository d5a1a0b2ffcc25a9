"""Pinhole camera model (3), (6)–(7) and the linear parameterisation of Property 1, (9)–(11).

θ = [d11 d12 d13 d14 d21 d22 d23 d24 d31 d32 d33] is D = [R_cam_base, t_cam_base] row-major
without d34 (see ../shared/paper/NOTES.md).
"""

from __future__ import annotations

import numpy as np

from clhbvs.frames import rotvec_to_matrix

K_AXIS = np.array([0.0, 0.0, 1.0])  # k = [0, 0, 1]ᵀ


def look_at_extrinsics(position_base: np.ndarray, look_at_base: np.ndarray) -> np.ndarray:
    """D = [R_cam_base, t_cam_base] of a camera at ``position_base`` looking at ``look_at_base``.

    Vision frame: z along the optical axis, y as close to base −z (down) as possible, x = y × z.
    """
    position_base = np.asarray(position_base, float)
    z = np.asarray(look_at_base, float) - position_base
    norm = np.linalg.norm(z)
    if norm < 1e-9:
        raise ValueError("camera.look_at_m coincides with camera.position_m")
    z = z / norm
    down = np.array([0.0, 0.0, -1.0])
    x = np.cross(down, z)
    if np.linalg.norm(x) < 1e-6:
        raise ValueError("camera optical axis is vertical: the image's up direction is undefined")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R_cam_base = np.vstack([x, y, z])
    t_cam_base = -R_cam_base @ position_base
    return np.hstack([R_cam_base, t_cam_base[:, None]])


def camera_centre(D: np.ndarray) -> np.ndarray:
    """The camera centre in {B}: c = −R_cam_baseᵀ t_cam_base  (3,)."""
    return -D[:, :3].T @ D[:, 3]


def bumped_extrinsics(D: np.ndarray, rotation_deg, translation_m) -> np.ndarray:
    """D after the camera is rotated (rotation vector in {B}, about its centre) and moved."""
    R_base_cam = D[:, :3].T
    c = -R_base_cam @ D[:, 3] + np.asarray(translation_m, float)
    R_base_cam = rotvec_to_matrix(np.deg2rad(rotation_deg)) @ R_base_cam
    return np.hstack([R_base_cam.T, (-R_base_cam.T @ c)[:, None]])


def tag_facing_camera(D: np.ndarray) -> np.ndarray:
    """R_base_tag of a tag facing the camera squarely: tag z against the optical axis, tag y
    along image up (the nominal orientation of the trajectory and the calibration poses)."""
    return D[:, :3].T @ np.diag([1.0, -1.0, -1.0])


def homogeneous(p: np.ndarray) -> np.ndarray:
    """[u, v, 1] of one pixel (2,) → (3,)."""
    return np.array([p[0], p[1], 1.0])


def theta_from_D(D: np.ndarray) -> np.ndarray:
    """θ (11,) from D (3, 4): all entries but d34."""
    return np.asarray(D, float).reshape(-1)[:11].copy()


def D_from_theta(theta: np.ndarray, d34: float) -> np.ndarray:
    """D (3, 4) from θ (11,) and d34."""
    return np.append(np.asarray(theta, float), d34).reshape(3, 4)


def project(K: np.ndarray, D: np.ndarray, P_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(6)–(7): pixels (N, 2) and depths z = d3ᵀ bx (N,) of base-frame points P_base (N, 3)."""
    Xc = P_base @ D[:, :3].T + D[:, 3]  # (N, 3) camera-frame points
    z = Xc[:, 2]
    uvw = Xc @ K.T
    return uvw[:, :2] / z[:, None], z


def regressor_B(gamma: np.ndarray) -> np.ndarray:
    """(10): B(γ) (11, 3) with γ, γ, γ[0:3] down the block diagonal; Bᵀθ = Dγ − d34 γ4 k."""
    out = np.zeros((11, 3))
    out[0:4, 0] = gamma
    out[4:8, 1] = gamma
    out[8:11, 2] = gamma[:3]
    return out


def Phi(K: np.ndarray, eta: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """(9): Φ(η, γ) = B(γ)(k ηᵀ − Kᵀ)  (11, 3).  η: (3,), γ: (4,).

    Row block i of B(γ)M is γ ⊗ M_i (γ[0:3] for the last), M = k ηᵀ − Kᵀ.
    """
    M = -K.T
    M[2] += eta
    out = np.empty((11, 3))
    out[0:4] = np.multiply.outer(gamma, M[0])
    out[4:8] = np.multiply.outer(gamma, M[1])
    out[8:11] = np.multiply.outer(gamma[:3], M[2])
    return out


def regressor_y(K: np.ndarray, eta: np.ndarray, gamma: np.ndarray, d34: float) -> np.ndarray:
    """(9): y(η, γ) = d34 γ4 (K k − η)  (3,)."""
    return d34 * gamma[3] * (K[:, 2] - eta)


def prediction_error(
    K: np.ndarray,
    p: np.ndarray,
    bx: np.ndarray,
    theta_hat: np.ndarray,
    d34: float,
    Phi_pb: np.ndarray | None = None,
) -> np.ndarray:
    """ε_p := y(p, bx) − Φᵀ(p, bx) θ̂  (Sec. IV, Fig. 5); zero for θ̂ = θ by (11).  (3,)
    ``Phi_pb``: Φ(K, p, bx) when the caller has it."""
    Phi_pb = Phi(K, p, bx) if Phi_pb is None else Phi_pb
    return regressor_y(K, p, bx, d34) - Phi_pb.T @ theta_hat


def distort(K: np.ndarray, dist, pix: np.ndarray, K_inv: np.ndarray | None = None) -> np.ndarray:
    """Pixels (N, 2) of the pinhole K as a lens with Brown–Conrady distortion ``dist`` = (k1,
    k2, p1, p2, k3) (OpenCV's order and model) forms them. ``K_inv``: np.linalg.inv(K), for a
    caller that distorts often with one K."""
    k1, k2, p1, p2, k3 = (float(v) for v in dist)
    xn = (_homogeneous_rows(pix) @ (np.linalg.inv(K) if K_inv is None else K_inv).T)[:, :2]
    x, y = xn[:, 0], xn[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return (np.stack([xd, yd, np.ones(len(pix))], axis=1) @ K.T)[:, :2]


def undistort(K: np.ndarray, dist, pix: np.ndarray, iterations: int = 20) -> np.ndarray:
    """The inverse of ``distort`` by fixed-point iteration (as OpenCV's undistortPoints, run
    to convergence: |error| < 1e-9 px for the mild lenses of the configs, tested). It stops
    early where an iteration changes nothing: every later one would return the same."""
    coeffs = tuple(float(v) for v in dist)
    xd = (_homogeneous_rows(pix) @ np.linalg.inv(K).T)[:, :2]
    und = np.ones((len(pix), 3))
    if len(pix) <= 16:  # a few points (the features): Python floats beat numpy calls
        for n, (ud, vd) in enumerate(xd.tolist()):
            u, v = ud, vd
            for _ in range(iterations):
                u_next, v_next = _undistort_step(u, v, ud, vd, coeffs)
                if u_next == u and v_next == v:
                    break
                u, v = u_next, v_next
            und[n, 0], und[n, 1] = u, v
    else:  # the same iteration on arrays (each point's doubles as above)
        ud, vd = xd[:, 0], xd[:, 1]
        u, v = ud, vd
        for _ in range(iterations):
            u_next, v_next = _undistort_step(u, v, ud, vd, coeffs)
            if np.array_equal(u_next, u) and np.array_equal(v_next, v):
                break
            u, v = u_next, v_next
        und[:, 0], und[:, 1] = u, v
    return (und @ K.T)[:, :2]


def _undistort_step(u, v, ud, vd, coeffs):
    """One fixed-point step of ``undistort`` (floats or arrays alike)."""
    k1, k2, p1, p2, k3 = coeffs
    r2 = u * u + v * v
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    du = 2.0 * p1 * u * v + p2 * (r2 + 2.0 * u * u)
    dv = p1 * (r2 + 2.0 * v * v) + 2.0 * p2 * u * v
    return (ud - du) / radial, (vd - dv) / radial


def _homogeneous_rows(x: np.ndarray) -> np.ndarray:
    """(N, 2) → (N, 3) with a column of ones (np.c_'s result, without its indexing cost)."""
    out = np.ones((len(x), 3))
    out[:, :2] = x
    return out


class Lens:
    """The lens between the scene and the controller: the true pinhole K and distortion form
    the raw image; the controller undistorts it with its calibrated K̂ and distortion and
    works in K̂'s pinhole frame from then on. Without distortion both maps are the identity."""

    def __init__(self, K_true, dist_true, K_hat, dist_hat):
        self.K_true, self.K_hat = np.asarray(K_true, float), np.asarray(K_hat, float)
        self.dist_true, self.dist_hat = list(dist_true), list(dist_hat)
        self._raw = any(self.dist_true)
        self.undistorts = any(self.dist_hat)  # False: to_controller is the identity

    def raw(self, pix_ideal: np.ndarray) -> np.ndarray:
        """Ideal pinhole pixels of K_true → the raw image's pixels."""
        return distort(self.K_true, self.dist_true, pix_ideal) if self._raw else pix_ideal

    def to_controller(self, pix_raw: np.ndarray) -> np.ndarray:
        """Raw pixels → the controller's undistorted pixels (K̂'s pinhole frame)."""
        return undistort(self.K_hat, self.dist_hat, pix_raw) if self.undistorts else pix_raw
