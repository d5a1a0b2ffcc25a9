import numpy as np

from clhbvs.camera import (
    D_from_theta,
    Phi,
    look_at_extrinsics,
    prediction_error,
    project,
    regressor_B,
    regressor_y,
    theta_from_D,
)
from clhbvs.frames import rotvec_to_matrix

K = np.array([[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]])


def random_D(rng):
    R = rotvec_to_matrix(rng.normal(size=3))
    return np.hstack([R, rng.normal(size=(3, 1))])


def test_B_identity(rng):
    """NOTES: B(γ)ᵀθ = Dγ − d34 γ4 k."""
    for _ in range(100):
        D = random_D(rng)
        g = rng.normal(size=4)
        lhs = regressor_B(g).T @ theta_from_D(D)
        assert np.allclose(lhs, D @ g - D[2, 3] * g[3] * np.array([0, 0, 1]))


def test_property1_identity(rng):
    """(9): η d3ᵀγ − K D γ = Φᵀ(η, γ) θ − y(η, γ) for any η, γ."""
    for _ in range(200):
        D = random_D(rng)
        eta, g = rng.normal(size=3), rng.normal(size=4)
        theta, d34 = theta_from_D(D), D[2, 3]
        lhs = eta * (D[2] @ g) - K @ D @ g
        assert np.allclose(lhs, Phi(K, eta, g).T @ theta - regressor_y(K, eta, g, d34), atol=1e-9)


def test_camera_model_11_and_zero_third_row(rng):
    """(11): y(p_i, bx_i) = Φᵀ(p_i, bx_i) θ for projected points; Φᵀ's 3rd row is zero."""
    D = look_at_extrinsics([1.8, 0.1, 0.7], [0.3, 0.0, 0.6])
    P = rng.uniform([0.1, -0.3, 0.3], [0.6, 0.3, 0.9], size=(50, 3))
    pix, z = project(K, D, P)
    for (u, v), X in zip(pix, P):
        p, bx = np.array([u, v, 1.0]), np.append(X, 1.0)
        assert np.allclose(
            Phi(K, p, bx).T @ theta_from_D(D), regressor_y(K, p, bx, D[2, 3]), atol=1e-9
        )
        assert np.allclose(Phi(K, p, bx)[:, 2], 0.0)
        assert np.allclose(prediction_error(K, p, bx, theta_from_D(D), D[2, 3]), 0, atol=1e-9)
    assert np.allclose(z, P @ D[2, :3] + D[2, 3])  # (7)


def test_look_at_convention():
    pos, tgt = np.array([1.8, 0.13, 0.73]), np.array([0.3, -0.05, 0.67])
    D = look_at_extrinsics(pos, tgt)
    R, t = D[:, :3], D[:, 3]
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(-R.T @ t, pos)  # camera centre
    z_axis = (tgt - pos) / np.linalg.norm(tgt - pos)
    assert np.allclose(R[2], z_axis)
    assert R[1] @ np.array([0, 0, 1.0]) < -0.99  # camera y points down
    assert abs(R[0, 2]) < 1e-12  # image x is horizontal
    # the target projects onto the principal point
    pix, _ = project(K, D, tgt[None])
    assert np.allclose(pix[0], K[:2, 2])


def test_theta_D_roundtrip(rng):
    D = random_D(rng)
    assert np.allclose(D_from_theta(theta_from_D(D), D[2, 3]), D)
