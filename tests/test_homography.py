import numpy as np
import pytest

from clhbvs.errors import HomographyMeasurer
from clhbvs.frames import rotvec_to_matrix
from clhbvs.homography import (
    decompose,
    estimate_homography,
    euclidean_homography,
    infer_plane_normal,
    rotation_given_normal,
)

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
