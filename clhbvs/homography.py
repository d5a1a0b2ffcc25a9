"""Homography estimation (4), normalisation to the Euclidean H of (1), and its decomposition.

Convention of (1): x_i = α_i (R̃ + (t̃/d_r) n_rᵀ) x_ri with x normalised image coordinates,
R̃ = R Rᵣᵀ the rotation from the reference plane pose to the current one, n_r the (constant)
unit normal of the reference plane ℵ_r in {C} with n_rᵀ X = d_r for points X of ℵ_r.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from clhbvs.frames import cross3, skew


def normalise(pts: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Hartley normalisation: centroid to 0, mean distance √2.

    pts: (N, 2) → (scale s, centroid c (2,), homogeneous normalised points (N, 3)).
    """
    xy = pts.tolist()  # a handful of points: plain floats beat numpy's per-call overhead
    n = len(xy)
    cx, cy = sum(p[0] for p in xy) / n, sum(p[1] for p in xy) / n
    d = sum(math.hypot(p[0] - cx, p[1] - cy) for p in xy) / n
    s = math.sqrt(2.0) / max(d, 1e-12)
    a = np.array([[(p[0] - cx) * s, (p[1] - cy) * s, 1.0] for p in xy])
    return s, np.array([cx, cy]), a


def square_to_quad(pts) -> np.ndarray | None:
    """The homography taking the unit square's corners (0,0), (1,0), (1,1), (0,1) to the four
    points, in closed form (Heckbert 1989); None if three of the points are collinear.

    pts: (4, 2) → (3, 3), last entry 1.
    """
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = pts.tolist()
    sx, sy = x0 - x1 + x2 - x3, y0 - y1 + y2 - y3
    dx1, dx2, dy1, dy2 = x1 - x2, x3 - x2, y1 - y2, y3 - y2
    den = dx1 * dy2 - dx2 * dy1
    scale = abs(x1 - x0) + abs(y1 - y0) + abs(x3 - x0) + abs(y3 - y0)
    if abs(den) <= 1e-12 * scale * scale:
        return None
    g = (sx * dy2 - dx2 * sy) / den
    h = (dx1 * sy - sx * dy1) / den
    return np.array(
        [
            [x1 - x0 + g * x1, x3 - x0 + h * x3, x0],
            [y1 - y0 + g * y1, y3 - y0 + h * y3, y0],
            [g, h, 1.0],
        ]
    )


@dataclass(frozen=True)
class ReferencePoints:
    """What estimate_homography reuses when the reference points are fixed."""

    normalised: tuple  # normalise(pts)
    square_inv: np.ndarray | None  # square_to_quad(pts)⁻¹ for N = 4

    @classmethod
    def of(cls, pts: np.ndarray) -> ReferencePoints:
        pts = np.asarray(pts, float)
        S = square_to_quad(pts) if pts.shape == (4, 2) else None
        return cls(normalise(pts), None if S is None else np.linalg.inv(S))


def estimate_homography(
    p_ref: np.ndarray, p_cur: np.ndarray, ref: ReferencePoints | None = None
) -> np.ndarray:
    """Projective homography G of (4), p_cur ∝ G p_ref.  p_ref, p_cur: (N, 2) pixels, N ≥ 4
    → G (3, 3) with ‖G‖_F = 1.

    Four points determine G exactly: G = S_cur S_ref⁻¹ through the unit square (square_to_quad).
    More points (or a collinear triple): the normalised DLT, least squares by SVD.
    ``ref``: ReferencePoints.of(p_ref), when the reference points are fixed (it is reused).
    """
    if ref is not None and ref.square_inv is not None and p_cur.shape == (4, 2):
        S = square_to_quad(p_cur)
        if S is not None:
            G = S @ ref.square_inv
            return G / math.sqrt(float(np.einsum("ij,ij->", G, G)))
    if ref is None or p_cur.shape != p_ref.shape:  # the per-tick path has checked shapes once
        p_ref = np.asarray(p_ref, float)
        p_cur = np.asarray(p_cur, float)
        if p_ref.shape != p_cur.shape or p_ref.ndim != 2 or p_ref.shape[1] != 2:
            raise ValueError(
                f"point arrays must both be (N, 2), got {p_ref.shape} and {p_cur.shape}"
            )
    n = p_ref.shape[0]
    if n < 4:
        raise ValueError(f"a homography needs at least 4 correspondences, got {n}")
    s1, c1, a = normalise(p_ref) if ref is None else ref.normalised
    s2, c2, b = normalise(p_cur)
    A = np.zeros((2 * n, 9))
    A[0::2, 3:6] = -a
    A[0::2, 6:9] = b[:, 1:2] * a
    A[1::2, 0:3] = a
    A[1::2, 6:9] = -b[:, 0:1] * a
    Gn = None
    if n == 4:  # exactly determined: fix the last entry (≠ 0 in normalised coordinates)
        try:
            Gn = np.append(np.linalg.solve(A[:, :8], -A[:, 8]), 1.0).reshape(3, 3)
        except np.linalg.LinAlgError:
            Gn = None
    if Gn is None:
        _, _, Vt = np.linalg.svd(A)  # least squares: the right singular vector of σ_min
        Gn = Vt[-1].reshape(3, 3)
    T1 = np.array([[s1, 0.0, -s1 * c1[0]], [0.0, s1, -s1 * c1[1]], [0.0, 0.0, 1.0]])
    T2_inv = np.array([[1 / s2, 0.0, c2[0]], [0.0, 1 / s2, c2[1]], [0.0, 0.0, 1.0]])
    G = T2_inv @ Gn @ T1
    return G / np.linalg.norm(G)


def middle_singular_value(M: np.ndarray) -> float:
    """σ2 of a 3×3 matrix: √ of the middle eigenvalue of MᵀM by the closed-form (trigonometric)
    solution of its characteristic cubic — a few µs, against ≈ 15 µs for a general SVD."""
    A = (M.T @ M).tolist()
    a, b, c = A[0][0], A[1][1], A[2][2]
    d, e, f = A[0][1], A[1][2], A[0][2]
    q = (a + b + c) / 3.0
    p1 = d * d + e * e + f * f
    p2 = (a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2.0 * p1
    if p2 < 1e-30 * max(q * q, 1e-300):  # a multiple of the identity
        return math.sqrt(max(q, 0.0))
    p = math.sqrt(p2 / 6.0)
    ba, bb, bc = (a - q) / p, (b - q) / p, (c - q) / p
    bd, be, bf = d / p, e / p, f / p
    r = 0.5 * (ba * (bb * bc - be * be) - bd * (bd * bc - be * bf) + bf * (bd * be - bb * bf))
    phi = math.acos(min(1.0, max(-1.0, r))) / 3.0
    l1 = q + 2.0 * p * math.cos(phi)
    l3 = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    return math.sqrt(max(3.0 * q - l1 - l3, 0.0))


def euclidean_homography(
    G: np.ndarray, K: np.ndarray, K_inv: np.ndarray, x_r1: np.ndarray
) -> tuple[np.ndarray, float]:
    """H = K⁻¹ G K scaled so that its middle singular value is 1 and e3ᵀ H x_r1 > 0.

    Returns (H, α) with α = z_r/z = 1 / (e3ᵀ H x_r1) the depth ratio of Q_e (1), (4).
    """
    H = K_inv @ G @ K
    H = H / middle_singular_value(H)
    s = H[2] @ x_r1
    if s < 0:
        H, s = -H, -s
    return H, 1.0 / s


@dataclass(frozen=True)
class HomographySolution:
    R: np.ndarray  # R̃ (3, 3)
    t_over_d: np.ndarray  # t̃ / d_r (3,)
    n: np.ndarray  # n_r (3,), unit


def decompose(H: np.ndarray, x_ref: np.ndarray | None = None) -> list[HomographySolution]:
    """All decompositions H = R + (t/d) nᵀ (Ma, Soatto, Košecká, Sastry, §5.3.3).

    H must be normalised (middle singular value 1). With ``x_ref`` (N, 3) normalised reference
    points, only the solutions that put every point in front of the camera (nᵀ x > 0) are kept
    (two, in general). A pure rotation (σ1 ≈ σ3) has no defined normal: returns [] then.
    """
    W, s, Vt = np.linalg.svd(H.T @ H)
    V = Vt.T
    if np.linalg.det(V) < 0:
        V = -V
    s1, s3 = s[0], s[2]
    if s1 - s3 < 1e-10:
        return []
    v1, v2, v3 = V[:, 0], V[:, 1], V[:, 2]
    a, b = np.sqrt(max(1.0 - s3, 0.0)), np.sqrt(max(s1 - 1.0, 0.0))
    den = np.sqrt(s1 - s3)
    sols = []
    for u in ((a * v1 + b * v3) / den, (a * v1 - b * v3) / den):
        U = np.column_stack([v2, u, skew(v2) @ u])
        Hv2, Hu = H @ v2, H @ u
        Wm = np.column_stack([Hv2, Hu, skew(Hv2) @ Hu])
        R = Wm @ U.T
        n = skew(v2) @ u
        t = (H - R) @ n
        sols.append(HomographySolution(R, t, n))
        sols.append(HomographySolution(R, -t, -n))
    if x_ref is not None:
        sols = [sol for sol in sols if np.all(x_ref @ sol.n > 0)]
    return sols


def infer_plane_normal(solution_sets: list[list[HomographySolution]]) -> np.ndarray:
    """The normal common to every frame's candidate set (n_r is constant over the run).

    Each frame offers (usually) two physically valid candidates; only the true normal recurs in
    all of them when the frames differ in motion. Uses no ground truth.
    """
    sets = [s for s in solution_sets if s]
    if len(sets) < 2:
        raise ValueError("need at least two non-degenerate homographies to infer the plane normal")
    best, best_cost = None, np.inf
    for cand in sets[0]:
        cost = sum(
            min(np.arccos(np.clip(cand.n @ o.n, -1, 1)) for o in other) for other in sets[1:]
        )
        if cost < best_cost:
            best, best_cost = cand.n, cost
    assert best is not None  # sets[0] holds candidates
    return best / np.linalg.norm(best)


def plane_basis(n_r: np.ndarray) -> np.ndarray:
    """Rows w1, w2, n_r: an orthonormal basis with w1, w2 spanning the plane ⊥ n_r.  (3, 3)"""
    w1 = cross3(n_r, [1.0, 0.0, 0.0] if abs(n_r[0]) < 0.9 else [0.0, 1.0, 0.0])
    w1 /= np.linalg.norm(w1)
    return np.vstack([w1, cross3(n_r, w1), n_r])


def rotation_given_normal(H: np.ndarray, n_r: np.ndarray, basis: np.ndarray | None = None):
    """R̃ from a normalised H and the known plane normal n_r.

    For w ⊥ n_r, H w = R̃ w exactly, so R̃ [w1 w2 n_r] = [a b a×b] with a = Hw1, b = Hw2; the
    nearest rotation (Procrustes) is robust to noise and continuous — no switching between
    solutions. ``basis``: plane_basis(n_r), if already known.

    Procrustes in closed form: with e1 = a/‖a‖, e2 ⊥ e1 in span(a, b), e3 = e1 × e2, the matrix
    [a b a×b] is [e1 e2 e3] diag(A2, ‖a×b‖) with A2 = [[‖a‖, e1ᵀb], [0, e2ᵀb]]; its polar factor
    is a rotation by θ = atan2(−e1ᵀb, ‖a‖ + e2ᵀb) in that plane (the 2-D polar factor of A2).
    """
    W = plane_basis(n_r) if basis is None else basis
    (h00, h01, h02), (h10, h11, h12), (h20, h21, h22) = H.tolist()
    (w0, w1, w2), (v0, v1, v2), _ = W.tolist()
    a0, a1, a2 = (
        h00 * w0 + h01 * w1 + h02 * w2,
        h10 * w0 + h11 * w1 + h12 * w2,
        h20 * w0 + h21 * w1 + h22 * w2,
    )
    b0, b1, b2 = (
        h00 * v0 + h01 * v1 + h02 * v2,
        h10 * v0 + h11 * v1 + h12 * v2,
        h20 * v0 + h21 * v1 + h22 * v2,
    )
    na = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    e0, e1_, e2_ = a0 / na, a1 / na, a2 / na
    p = e0 * b0 + e1_ * b1 + e2_ * b2  # e1ᵀ b
    f0, f1, f2 = b0 - p * e0, b1 - p * e1_, b2 - p * e2_
    nf = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)  # e2ᵀ b
    f0, f1, f2 = f0 / nf, f1 / nf, f2 / nf
    th = math.atan2(-p, na + nf)
    c, s = math.cos(th), math.sin(th)
    r = np.array(
        [
            [c * e0 + s * f0, -s * e0 + c * f0, e1_ * f2 - e2_ * f1],
            [c * e1_ + s * f1, -s * e1_ + c * f1, e2_ * f0 - e0 * f2],
            [c * e2_ + s * f2, -s * e2_ + c * f2, e0 * f1 - e1_ * f0],
        ]
    )  # the images of w1, w2, n_r
    return r @ W
