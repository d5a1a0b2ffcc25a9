import numpy as np
import pytest

from clhbvs.frames import rotvec_to_matrix
from clhbvs.homography import (
    decompose,
    estimate_homography,
    euclidean_homography,
    infer_plane_normal,
    rotation_given_normal,
)
from clhbvs.measurement import HomographyMeasurer

K = np.array([[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]])
K_INV = np.linalg.inv(K)
SQUARE = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.2, 0.2, 0.0], [0.0, 0.2, 0.0]])


def tag_pose(rng, depth=1.5):
    """A tag pose in {C} roughly facing the camera."""
    R = rotvec_to_matrix(rng.normal(scale=0.35, size=3)) @ np.diag([1.0, -1.0, -1.0])
    t = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2), depth + rng.uniform(-0.3, 0.3)])
    return R, t


def pixels(R, t):
    X = SQUARE @ R.T + t
    return (X @ K.T)[:, :2] / X[:, 2:3], X


def test_dlt_exact_and_overdetermined(rng):
    for _ in range(50):
        G = rng.normal(size=(3, 3)) + 3 * np.eye(3)
        pr = rng.uniform(0, 600, size=(8, 2))
        h = np.c_[pr, np.ones(8)] @ G.T
        pc = h[:, :2] / h[:, 2:3]
        Ge = estimate_homography(pr, pc)
        assert np.allclose(Ge / Ge[2, 2], G / G[2, 2], rtol=1e-6, atol=1e-8)


def test_four_point_closed_form_equals_dlt(rng):
    """Four points: G = S_cur S_ref⁻¹ (unit square) is the DLT's exact solution, up to sign."""
    from clhbvs.homography import ReferencePoints, square_to_quad

    unit = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    for _ in range(200):
        R, t = tag_pose(rng)
        pr, _ = pixels(*tag_pose(rng))
        pc, _ = pixels(R, t)
        pc = pc + rng.normal(scale=0.5, size=pc.shape)  # not a rigid motion of the reference
        S = square_to_quad(pc)
        h = np.c_[unit, np.ones(4)] @ S.T
        assert np.allclose(h[:, :2] / h[:, 2:3], pc, atol=1e-9)
        G_closed = estimate_homography(pr, pc, ReferencePoints.of(pr))
        G_dlt = estimate_homography(pr, pc)
        assert np.isclose(np.linalg.norm(G_closed), 1.0)
        assert min(np.abs(G_closed - G_dlt).max(), np.abs(G_closed + G_dlt).max()) < 1e-9
    collinear = np.array([[5.0, 8.0], [0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])  # points 1, 2, 3
    assert square_to_quad(collinear) is None
    G = estimate_homography(pr, collinear, ReferencePoints.of(pr))  # falls back to the DLT
    assert np.allclose(G, estimate_homography(pr, collinear))


def test_rotation_given_normal_is_the_procrustes_rotation(rng):
    """The closed form equals the SVD nearest rotation of [Hw1 Hw2 Hw1×Hw2] W, noisy H too."""
    from clhbvs.frames import project_to_so3
    from clhbvs.homography import plane_basis

    for _ in range(300):
        H = rotvec_to_matrix(rng.normal(size=3)) + rng.normal(scale=0.05, size=(3, 3))
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        W = plane_basis(n)
        a, b = H @ W[0], H @ W[1]
        R_svd = project_to_so3(np.column_stack([a, b, np.cross(a, b)]) @ W)
        R = rotation_given_normal(H, n)
        assert np.allclose(R, R_svd, atol=1e-12)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) > 0


def test_middle_singular_value(rng):
    from clhbvs.homography import middle_singular_value

    for _ in range(500):
        M = rng.normal(size=(3, 3)) * rng.uniform(0.01, 100)
        assert np.isclose(
            middle_singular_value(M), np.linalg.svd(M, compute_uv=False)[1], rtol=1e-9
        )
    assert np.isclose(middle_singular_value(2 * np.eye(3)), 2.0)
    assert np.isclose(middle_singular_value(np.diag([3.0, 1.0, 1.0])), 1.0)


def test_dlt_rejects_bad_input():
    with pytest.raises(ValueError, match="at least 4"):
        estimate_homography(np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        estimate_homography(np.zeros((4, 2)), np.zeros((5, 2)))


def test_decomposition_against_ground_truth_200_poses(rng):
    """(1): over 200 random poses, R̃, α and n_r recovered from pixels alone."""
    R_r, t_r = tag_pose(rng)
    p_ref, X_ref = pixels(R_r, t_r)
    n_r = -R_r[:, 2] if (-R_r[:, 2]) @ X_ref[0] > 0 else R_r[:, 2]  # nᵀX = d_r > 0
    x_ref = np.c_[p_ref, np.ones(4)] @ K_INV.T
    sets = []
    for _ in range(200):
        R, t = tag_pose(rng)
        p, X = pixels(R, t)
        H, alpha = euclidean_homography(estimate_homography(p_ref, p), K, K_INV, x_ref[0])
        R_tilde = R @ R_r.T
        assert np.isclose(alpha, X_ref[0, 2] / X[0, 2], rtol=1e-9)  # α = z_r / z
        sols = decompose(H, x_ref)
        assert 1 <= len(sols) <= 2
        assert min(np.abs(s.R - R_tilde).max() for s in sols) < 1e-7
        assert min(np.linalg.norm(s.n - n_r) for s in sols) < 1e-7
        assert np.allclose(rotation_given_normal(H, n_r), R_tilde, atol=1e-8)
        sets.append(sols)
    assert np.allclose(infer_plane_normal(sets[:20]), n_r, atol=1e-7)


def test_measurer_noise_is_graceful(rng):
    R_r, t_r = tag_pose(rng)
    p_ref, _ = pixels(R_r, t_r)
    m = HomographyMeasurer(K, p_ref)
    m.fix_normal([pixels(*tag_pose(rng))[0] for _ in range(10)])
    R, t = tag_pose(rng)
    p, _ = pixels(R, t)
    err = [
        np.linalg.norm(m.measure(p + rng.normal(0, 0.5, p.shape)).vartheta - m.measure(p).vartheta)
        for _ in range(100)
    ]
    assert np.median(err) < 0.2  # rad, for a ≈ 80 px tag and 0.5 px noise
    with pytest.raises(RuntimeError, match="normal"):
        HomographyMeasurer(K, p_ref).measure(p)
