import numpy as np

from clhbvs.camera import look_at_extrinsics
from clhbvs.frames import matrix_to_rotvec
from clhbvs.trajectory import Excitation, TagTrajectory, desired_features, desired_features_many

K = np.array([[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]])
D = look_at_extrinsics([1.808, 0.131, 0.726], [0.32, -0.05, 0.675])
R0 = D[:, :3].T @ np.diag([1.0, -1.0, -1.0])
P_TAG = np.array([[0.0, 0, 0], [0.2, 0, 0], [0.2, 0.2, 0], [0, 0.2, 0]])


def make():
    return TagTrajectory(
        [0, 30, 60, 100],
        [[0.35, -0.15, 0.5], [0.3, -0.05, 0.56], [0.4, -0.2, 0.44], [0.33, -0.1, 0.52]],
        np.deg2rad([[0, 0, 0], [0, 6, 8], [5, -6, 0], [0, 0, -5]]),
        R0,
        [
            Excitation(
                0.0,
                25.0,
                np.array([0.12, 0.15, 0.12]),
                np.deg2rad([6, 6, 6]),
                np.array([0.13, 0.21, 0.17]),
            )
        ],
    )


def test_velocities_are_exact_derivatives():
    tr, h = make(), 1e-6
    for t in np.linspace(0.01, 99.9, 97):
        s, sp, sm = tr.sample(t), tr.sample(t + h), tr.sample(t - h)
        assert np.allclose((sp.p - sm.p) / (2 * h), s.v, atol=1e-6)
        w_num = matrix_to_rotvec(sp.R @ sm.R.T) / (2 * h)
        assert np.allclose(w_num, s.w, atol=1e-6)


def test_c2_at_segment_and_window_boundaries():
    tr, h = make(), 1e-4
    for tb in (25.0, 30.0, 60.0):
        acc = [
            (tr.sample(t + h).v - tr.sample(t - h).v) / (2 * h) for t in (tb - 2 * h, tb + 2 * h)
        ]
        assert np.allclose(acc[0], acc[1], atol=1e-3)
        assert np.allclose(tr.sample(tb - 1e-9).v, tr.sample(tb + 1e-9).v, atol=1e-6)


def test_excitation_is_three_dimensional():
    tr = make()
    P = np.array([tr.sample(t).p for t in np.linspace(0, 25, 500)])
    sv = np.linalg.svd(P - P.mean(0), compute_uv=False)
    assert sv[2] / sv[0] > 0.2  # not planar, not a line


def test_desired_feature_derivatives():
    tr, h = make(), 1e-6
    R_ref = D[:, :3] @ R0
    for t in np.linspace(0.5, 99.0, 25):
        f = desired_features(K, D, P_TAG, tr.sample(t), R_ref, 1.5)
        fp = desired_features(K, D, P_TAG, tr.sample(t + h), R_ref, 1.5)
        fm = desired_features(K, D, P_TAG, tr.sample(t - h), R_ref, 1.5)
        assert np.allclose((fp.p_ed - fm.p_ed) / (2 * h), f.pdot_ed, rtol=1e-5, atol=1e-5)
        assert np.allclose((fp.vartheta_d - fm.vartheta_d) / (2 * h), f.varthetadot_d, atol=1e-6)
        assert np.isclose(f.alpha_d, 1.5 / f.z_d)


def _bits(a) -> bytes:
    return np.asarray(a, float).tobytes()


def _simd_pow() -> bool:
    """NumPy dispatches its AVX-512 (SVML) pow, exp and sin on arrays here: they differ from the
    scalar routines in the last bits (measured: sin³ by np.power in 25 of 1 001 values)."""
    from numpy._core._multiarray_umath import __cpu_features__

    return bool(__cpu_features__.get("AVX512_SKX"))


def _same(a, b) -> bool:
    """Bit for bit; on an AVX-512 CPU to 1e-13 relative and 1e-15 absolute (the array and the
    scalar routines' last bits: measured ≤ 1.1e-16 on the poses' entries)."""
    if not _simd_pow():
        return _bits(a) == _bits(b)
    return np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-13, atol=1e-15)


def test_sampled_together_the_trajectory_has_the_bits_of_one_sample_at_a_time():
    """sample_many and desired_features_many (the reference generated ahead of the loop) give
    exactly what sample and desired_features give one instant at a time (to the last bits
    where NumPy's AVX-512 routines take the arrays): before, on and after the waypoints, at both
    ends of the excitation window, at a rest (φ = 0 rotation)."""
    tr = make()
    rest = TagTrajectory([0, 10], [[0.35, -0.15, 0.5]] * 2, np.zeros((2, 3)), R0)
    ts = np.r_[np.arange(0, 3600) / 30.0, [0.0, 25.0, 30.0, 60.0, 100.0, 120.0, 1e-9, 24.999999]]
    for traj in (tr, rest):
        many = traj.sample_many(ts)
        one = [traj.sample(float(t)) for t in ts]
        for a, b in zip(one, many, strict=True):
            assert all(_same(getattr(a, f), getattr(b, f)) for f in "pvRw")
        D1 = [desired_features(K, D, P_TAG, s, R0.T @ D[:, :3].T, 1.2) for s in one]
        D2 = desired_features_many(K, D, P_TAG, many, R0.T @ D[:, :3].T, 1.2)
        fields = ("p_d", "p_ed", "pdot_ed", "vartheta_d", "varthetadot_d", "alpha_d", "z_d")
        for a, b in zip(D1, D2, strict=True):
            assert all(_same(getattr(a, f), getattr(b, f)) for f in fields)
    assert np.array_equal(rest.sample_many([3.0])[0].R, R0)  # the φ < 1e-6 series taken
