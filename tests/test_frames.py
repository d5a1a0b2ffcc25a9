import numpy as np

from clhbvs.frames import L_omega, left_jacobian, matrix_to_rotvec, rotvec_to_matrix, skew


def random_rotvec(rng, max_angle=np.pi - 1e-3):
    axis = rng.normal(size=3)
    return axis / np.linalg.norm(axis) * rng.uniform(0, max_angle)


def test_rotvec_roundtrip(rng):
    for _ in range(500):
        rv = random_rotvec(rng)
        R = rotvec_to_matrix(rv)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(matrix_to_rotvec(R), rv, atol=1e-8)


def test_rotvec_near_pi_and_zero():
    for phi in (np.pi - 1e-7, np.pi - 1e-5, 1e-9, 0.0):
        rv = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5]) * phi
        R = rotvec_to_matrix(rv)
        assert np.allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R, atol=1e-6)


def test_skew_is_cross_product(rng):
    a, b = rng.normal(size=(2, 3))
    assert np.allclose(skew(a) @ b, np.cross(a, b))


def test_L_omega_against_numerical_derivative(rng):
    """(16): ϑ̇ = L_ω(ϑ) ω for dR/dt = [ω]× R, checked by differentiating the angle-axis."""
    h = 1e-6
    for _ in range(200):
        rv = random_rotvec(rng, 3.0)
        w = rng.normal(size=3)
        R = rotvec_to_matrix(rv)
        Rp, Rm = rotvec_to_matrix(w * h) @ R, rotvec_to_matrix(-w * h) @ R
        num = (matrix_to_rotvec(Rp) - matrix_to_rotvec(Rm)) / (2 * h)
        assert np.allclose(L_omega(rv) @ w, num, atol=1e-6 * (1 + np.linalg.norm(num)))


def test_L_omega_paper_form_equals_cot_form(rng):
    """NOTES: sinc(φ)/sinc²(φ/2) = (φ/2) cot(φ/2)."""
    for _ in range(50):
        rv = random_rotvec(rng)
        phi = np.linalg.norm(rv)
        S = skew(rv / phi)
        ref = np.eye(3) - 0.5 * phi * S + (1 - 0.5 * phi / np.tan(0.5 * phi)) * S @ S
        assert np.allclose(L_omega(rv), ref, atol=1e-12)


def test_left_jacobian_inverts_L_omega(rng):
    for _ in range(100):
        rv = random_rotvec(rng)
        assert np.allclose(left_jacobian(rv) @ L_omega(rv), np.eye(3), atol=1e-9)


def test_matrix_to_quaternion_round_trip_and_sign(rng):
    """Both branches (trace > 0 and rotations near π), unit norm, w ≥ 0, and pybullet agrees."""
    import pybullet as pb

    from clhbvs.frames import matrix_to_quat_xyzw, quat_xyzw_to_matrix

    rvs = [rng.normal(size=3) for _ in range(200)]
    near_pi = rng.normal(size=(50, 3))
    rvs += [(np.pi - 1e-3 * rng.uniform()) * v / np.linalg.norm(v) for v in near_pi]
    for rv in rvs:
        R = rotvec_to_matrix(rv)
        q = matrix_to_quat_xyzw(R)
        assert np.isclose(np.linalg.norm(q), 1.0) and q[3] >= 0
        assert np.allclose(quat_xyzw_to_matrix(q), R, atol=1e-12)
        assert np.allclose(np.reshape(pb.getMatrixFromQuaternion(q.tolist()), (3, 3)), R, atol=1e-9)
