import numpy as np

from clhbvs.camera import Phi, look_at_extrinsics, project, theta_from_D, y
from clhbvs.estimator import Estimator, ExcitationWindow, RegressorFilter, regularized_inverse

K = np.array([[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]])
D = look_at_extrinsics([1.808, 0.131, 0.726], [0.32, -0.05, 0.675])
THETA, D34 = theta_from_D(D), D[2, 3]


def samples(rng, n, noise=0.0):
    """Φ, y of Q_e at n random 3-D positions in front of the camera."""
    P = rng.uniform([0.2, -0.3, 0.35], [0.5, 0.1, 0.65], size=(n, 3))
    pix, _ = project(K, D, P)
    pix = pix + rng.normal(0, noise, pix.shape) if noise else pix
    for (u, v), X in zip(pix, P):
        p, bx = np.array([u, v, 1.0]), np.append(X, 1.0)
        yield Phi(K, p, bx), y(K, p, bx, D34)


def test_regularized_inverse_properties(rng):
    """(33): Ψ_ϱ⁺ is PD; 0 ≤ Ψ_ϱ⁺Ψ ≤ I; Ψ_ϱ⁺Ψ = I iff Ψ ≥ ϱI; = 0 iff Ψ = 0."""
    rho = 3.0
    for _ in range(50):
        A = rng.normal(size=(11, 5))
        Psi = A @ A.T * rng.uniform(0.1, 10)
        Pinv, lam = regularized_inverse(Psi, rho)
        assert np.all(np.linalg.eigvalsh(Pinv) > 0)
        ev = np.linalg.eigvals(Pinv @ Psi).real
        assert ev.min() > -1e-9 and ev.max() < 1 + 1e-9
        assert np.allclose(lam, np.linalg.eigvalsh(Psi))
    Psi = np.diag(np.linspace(3.0, 50.0, 11))
    assert np.allclose(regularized_inverse(Psi, 3.0)[0] @ Psi, np.eye(11))
    assert np.allclose(regularized_inverse(np.zeros((11, 11)), 3.0)[0] @ np.zeros((11, 11)), 0)


def test_window_integrates_and_freezes(rng):
    dt = 0.1
    w = ExcitationWindow(t_e=2.0, tau_d=1.0, dt=dt)
    data = list(samples(rng, 40))
    for k, (P, yy) in enumerate(data):
        w.add(k * dt, P, yy)
        if k == 15:  # sliding window of the last 10 samples
            ref = sum(Pi @ Pi.T for Pi, _ in data[6:16]) * dt
            assert np.allclose(w.Psi, ref)
    assert w.frozen and np.isclose(w.t_frozen, 2.0)
    ref = sum(Pi @ Pi.T for Pi, _ in data[10:20]) * dt  # frozen at T_e: samples 1.0 … 1.9 s
    assert np.allclose(w.Psi, ref)
    assert np.allclose(w.Psi @ THETA, w.Psi_y)  # Ψ_e θ = ∫ Φ y (exact data)


def test_filter_keeps_the_identity(rng):
    f = RegressorFilter(0.3, 1 / 30)
    for P, yy in samples(rng, 100):
        Pf, yf = f(P, yy)
        assert np.allclose(Pf.T @ THETA, yf, atol=1e-9)


def test_composite_term_alone_converges(rng):
    """With exciting data and no tracking terms, (34) drives θ̂ to θ (IE ⇒ convergence)."""
    dt = 1 / 30
    est = Estimator("composite", THETA + rng.normal(0, 0.3, 11), 0.4, 15.0, 3.0, 5.0, 5.0, dt)
    zero = np.zeros(11)
    data = list(samples(rng, 600))
    for k, (P, yy) in enumerate(data):
        est.step(k * dt, P * 3, yy * 3, zero, zero)  # ×3: excitation well above ϱ
    assert est.window.frozen and est.psi_min_eig > 3.0
    assert np.linalg.norm(est.theta_hat - THETA) / np.linalg.norm(THETA) < 1e-6


def test_gradient_and_fixed_do_not_use_the_composite_term(rng):
    dt = 1 / 30
    th0 = THETA + 0.2
    g = Estimator("gradient", th0, 0.4, 15.0, 3.0, 5.0, 5.0, dt)
    f = Estimator("fixed", th0, 0.4, 15.0, 3.0, 5.0, 5.0, dt)
    zero = np.zeros(11)
    for k, (P, yy) in enumerate(samples(rng, 300)):
        g.step(k * dt, P, yy, zero, zero)
        f.step(k * dt, P, yy, zero, zero)
    assert np.allclose(g.theta_hat, th0) and np.allclose(f.theta_hat, th0)
    assert g.psi_min_eig > 0  # Ψ_e is still accumulated for logging
