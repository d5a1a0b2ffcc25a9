"""Pose measurement from the image and the extended errors (13)–(18).

``HomographyMeasurer`` turns four pixels into (R̃, α) using the reference pixels p_ri and the
(once inferred, then constant) reference-plane normal n_r.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from clhbvs.frames import matrix_to_rotvec
from clhbvs.homography import (
    ReferencePoints,
    decompose,
    estimate_homography,
    euclidean_homography,
    infer_plane_normal,
    plane_basis,
    rotation_given_normal,
)

MIN_TRIANGLE_AREA_PX2 = 25.0  # below this, four points no longer define a homography well


class DegenerateMeasurement(ValueError):
    """The features do not determine a pose (near-collinear points, tag edge-on)."""


def min_triangle_area(p: np.ndarray) -> float:
    """Smallest area of the triangles formed by three of the points.  p: (N, 2) pixels."""
    pts = p.tolist()  # plain floats: far cheaper than numpy scalars for a handful of points
    n, best = len(pts), float("inf")
    for i in range(n):
        xi, yi = pts[i]
        for j in range(i + 1, n):
            ax, ay = pts[j][0] - xi, pts[j][1] - yi
            for k in range(j + 1, n):
                bx, by = pts[k][0] - xi, pts[k][1] - yi
                best = min(best, 0.5 * abs(ax * by - ay * bx))
    return best


@dataclass(slots=True)
class PoseMeasurement:
    R_tilde: np.ndarray  # R̃ = R Rᵣᵀ (3, 3)
    alpha: float  # α = z_r / z of Q_e
    vartheta: np.ndarray  # ϑ = μφ of R̃ (14) (3,)


class HomographyMeasurer:
    """(1)–(5), (14)–(15): pixels of the N ≥ 4 points → (R̃, α, ϑ)."""

    def __init__(self, K: np.ndarray, p_ref: np.ndarray):
        self.K = np.asarray(K, float)
        self.K_inv = np.linalg.inv(self.K)
        self.p_ref = np.asarray(p_ref, float)  # (N, 2)
        self.x_ref = np.c_[self.p_ref, np.ones(len(self.p_ref))] @ self.K_inv.T  # (N, 3)
        self._ref = ReferencePoints.of(self.p_ref)
        self._n_r: np.ndarray | None = None
        self._basis: np.ndarray | None = None

    @property
    def n_r(self) -> np.ndarray | None:
        return self._n_r

    @n_r.setter
    def n_r(self, n: np.ndarray) -> None:
        self._n_r = np.asarray(n, float)
        self._basis = plane_basis(self._n_r)

    def H_alpha(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        G = estimate_homography(self.p_ref, p, self._ref)
        return euclidean_homography(G, self.K, self.K_inv, self.x_ref[0])

    def fix_normal(self, frames: list[np.ndarray]) -> np.ndarray:
        """Infer n_r from several pixel frames (e.g. the known desired trajectory)."""
        sets = [decompose(self.H_alpha(p)[0], self.x_ref) for p in frames]
        n_r = infer_plane_normal(sets)
        self.n_r = n_r
        return n_r

    def measure(self, p: np.ndarray) -> PoseMeasurement:
        """Raises DegenerateMeasurement for near-collinear points (a tag seen edge-on)."""
        if self.n_r is None:
            raise RuntimeError("the reference-plane normal is not fixed yet (call fix_normal)")
        area = min_triangle_area(p)
        if area < MIN_TRIANGLE_AREA_PX2:
            raise DegenerateMeasurement(
                f"near-collinear features (smallest triangle {area:.1f} px²)"
            )
        H, alpha = self.H_alpha(p)
        if not (np.all(np.isfinite(H)) and 0 < alpha < np.inf):
            raise DegenerateMeasurement("the homography is degenerate")
        R = rotation_given_normal(H, self.n_r, self._basis)
        return PoseMeasurement(R, alpha, matrix_to_rotvec(R))


def extended_translation(p_e1: np.ndarray, alpha: float) -> np.ndarray:
    """(17): p_e = [u, v, −ln α].  p_e1: pixel (2,) of Q_e."""
    return np.array([p_e1[0], p_e1[1], -np.log(alpha)])


def extended_errors(
    p_e1: np.ndarray, alpha: float, vartheta: np.ndarray, p_ed: np.ndarray, vartheta_d: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(18) e_v = p_e − p_ed and (13) e_ω = ϑ − ϑ_d."""
    return extended_translation(p_e1, alpha) - p_ed, vartheta - vartheta_d
