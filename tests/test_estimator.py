import numpy as np
import pytest
from conftest import estimator, learning_data

from clhbvs.camera import Phi, look_at_extrinsics, project, regressor_y, theta_from_D
from clhbvs.estimators import (
    ESTIMATORS,
    ExcitationWindow,
    QeRegressor,
    RegressorFilter,
    regularized_inverse,
)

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
        yield Phi(K, p, bx), regressor_y(K, p, bx, D34)


P_TAG = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.2, 0.2, 0.0], [0.0, 0.2, 0.0]])


def tag_samples(rng, n, noise=0.0, t0=0.0, dt=1 / 30, Y=None):
    """(t, data items) of a tag at n random poses in front of the camera: Φ, y of Q_e and the
    four corners' pixels (noise: std in px) and base positions; Y1 q̇, Y2 K_p e_v from ``Y``
    (a callable of rng, default zero)."""
    from clhbvs.camera import tag_facing_camera
    from clhbvs.frames import rotvec_to_matrix

    R0 = tag_facing_camera(D)
    for k in range(n):
        X = rng.uniform([0.2, -0.3, 0.35], [0.5, 0.1, 0.65])
        R = rotvec_to_matrix(rng.normal(0, 0.15, 3)) @ R0
        corners = X + P_TAG @ R.T
        pix, _ = project(K, D, corners)
        pix = pix + rng.normal(0, noise, pix.shape) if noise else pix
        p, bx = np.array([*pix[0], 1.0]), np.append(corners[0], 1.0)
        g1, g2 = (np.zeros(11), np.zeros(11)) if Y is None else (Y(rng), Y(rng))
        yield (
            t0 + k * dt,
            learning_data(Phi(K, p, bx), regressor_y(K, p, bx, D34), g1, g2, pix, corners, K),
        )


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
    # (33) with Ψ = 0: every eigenvalue is below ϱ, so Ψ_ϱ⁺ = I/ϱ exactly
    assert np.allclose(regularized_inverse(np.zeros((11, 11)), 3.0)[0], np.eye(11) / 3.0)
    # eigenvalues straddling ϱ: those below are replaced by ϱ, those above inverted
    U = np.linalg.qr(rng.normal(size=(11, 11)))[0]
    lam = np.array([0.1, 0.5, 1.0, 2.0, 2.9, 3.1, 5.0, 8.0, 10.0, 20.0, 40.0])
    expect = U @ np.diag(1 / np.maximum(lam, 3.0)) @ U.T
    assert np.allclose(regularized_inverse(U @ np.diag(lam) @ U.T, 3.0)[0], expect, atol=1e-12)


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
    th0 = THETA + rng.normal(0, 0.3, 11)
    est = estimator("composite", th0, 1.0, dt, t_e_s=5.0, tau_d_s=5.0)
    for k, (P, yy) in enumerate(samples(rng, 600)):
        est.step(k * dt, learning_data(P * 3, yy * 3))  # ×3: excitation above ϱ
    assert est.window.frozen and est.psi_min_eig > 3.0
    assert np.linalg.norm(est.theta_hat - THETA) / np.linalg.norm(THETA) < 1e-6


@pytest.mark.parametrize("kind", ["composite", "gradient", "fixed"])
def test_update_is_the_law_of_its_kind(rng, kind):
    """One step of each kind against a direct evaluation of (34) with non-zero gradient and
    passivity terms: θ̂⁺ = θ̂ + dt Γ(Y1 q̇ − Y2 K_p e_v − κ Ψ_ϱ⁺ ξ), κ = 0 for gradient, no
    motion at all for the calibrated baseline."""
    dt, gamma, kappa, rho = 1 / 30, 0.4, 15.0, 3.0
    th0 = THETA + rng.normal(0, 0.1, 11)
    est = estimator(kind, th0, D34, dt)
    data = list(samples(rng, 60))
    for k, (P, yy) in enumerate(data):
        Y1q, Y2e = rng.normal(size=11), rng.normal(size=11)
        before = est.theta_hat.copy()
        xi = est.step(k * dt, learning_data(P, yy, Y1q, Y2e))
        Psi = sum(Pi @ Pi.T for Pi, _ in data[: k + 1]) * dt  # window not full, not frozen
        Psi_y = sum(Pi @ yi for Pi, yi in data[: k + 1]) * dt
        assert np.allclose(xi, Psi @ before - Psi_y, atol=1e-9)  # (32) at the θ̂ of the step
        lam, U = np.linalg.eigh(Psi)
        Psi_rho_inv = U @ np.diag(1 / np.maximum(lam, rho)) @ U.T  # (33)
        k_eff = kappa if kind == "composite" else 0.0
        expect = before + dt * gamma * (Y1q - Y2e - k_eff * Psi_rho_inv @ xi)
        if kind == "fixed":
            expect = before
        assert np.allclose(est.theta_hat, expect, rtol=1e-12, atol=1e-12)


def test_every_kind_starts_where_its_options_say(rng):
    """θ̂(0): estimator.theta0 for the kinds that have one, θ̂_r for the calibrated baseline
    (which has no theta0 option)."""
    from clhbvs.estimators import options_of

    theta_ref = rng.normal(size=11)
    for name, kind in ESTIMATORS.items():
        has = "theta0" in options_of(name)
        cfg = kind.options(kind=name, **({"theta0": [0.5] * 11} if has else {}))
        th = cfg.initial_theta(theta_ref)
        assert np.array_equal(th, np.full(11, 0.5) if has else theta_ref)
    assert "theta0" not in options_of("fixed")


@pytest.mark.parametrize("kind", list(ESTIMATORS))
def test_contract_of_every_kind(rng, kind):
    """Any registered kind: returns ξ of (32) for the θ̂ it held, keeps the same Ψ_e as every
    other kind (the data side is shared), moves θ̂ by at most dt γ(‖Y1 q̇‖ + ‖Y2 K_p e_v‖ +
    κ‖ξ‖/ϱ) (‖Ψ_ϱ⁺‖ ≤ 1/ϱ by (33)), emits only schema events, and restarts cleanly."""
    from clhbvs.recording.schema import EVENT_KINDS

    dt = 1 / 30
    est = estimator(kind, THETA + rng.normal(0, 0.1, 11), D34, dt, t_e_s=1.0, tau_d_s=1.0)
    ref = estimator("composite", THETA, D34, dt, t_e_s=1.0, tau_d_s=1.0)
    for t, data in tag_samples(rng, 45, Y=lambda r: r.normal(size=11)):
        before = est.theta_hat.copy()
        xi = est.step(t, data)
        ref.step(t, data)
        s = data[QeRegressor]
        assert np.array_equal(est.window.Psi, ref.window.Psi)
        # the data term's target: ∫Φy (the paper), or the ML pose once it has started
        target = getattr(est, "theta_ml", None)
        Psi_theta = est.window.Psi_y if target is None else est.window.Psi @ target
        assert np.allclose(xi, est.window.Psi @ before - Psi_theta, atol=1e-9)
        bound = (
            dt
            * 0.4
            * (
                np.linalg.norm(s.Y1_qdot)
                + np.linalg.norm(s.Y2_Kp_ev)
                + 15.0 / 3.0 * np.linalg.norm(xi)
            )
        )
        assert np.linalg.norm(est.theta_hat - before) <= bound * (1 + 1e-12)
    assert est.window.frozen  # T_e = 1 s passed
    assert all(name in EVENT_KINDS for _, name, _ in est.events)
    est.restart_learning(2.0, "test")
    assert not est.window.frozen and not est.window.Psi.any() and est.psi_min_eig == 0.0
    assert est.events[-1] == (2.0, "learning_restarted", "test")


@pytest.mark.system
def test_a_new_kind_with_its_own_data_item_is_one_module_and_one_entry(monkeypatch):
    """tests/toy_kind.py declares a data item nothing else provides (the joint speed); with one
    registry entry the closed loop builds it, provides exactly that item at every measured tick,
    and the kind learns."""
    from conftest import setup_of, tiny_dict
    from toy_kind import JointSpeed, Toy, ToyOptions

    from clhbvs.config_io import build_config
    from clhbvs.estimators import EstimatorKind
    from clhbvs.experiment import run_experiment
    from clhbvs.recording.records import GroundTruth, TickRecord
    from clhbvs.recording.sink import MemorySink

    monkeypatch.setitem(ESTIMATORS, "toy", EstimatorKind(Toy, ToyOptions, "toy"))
    cfg = build_config(tiny_dict(), "x")
    opts = ToyOptions(**{**cfg.estimator.model_dump(), "kind": "toy", "speed_scale": 0.5})
    cfg = cfg.model_copy(update={"estimator": opts})
    sink = MemorySink()
    built: list = []
    real = ESTIMATORS["toy"].cls

    class Spy(real):
        def __init__(self, *a):
            super().__init__(*a)
            built.append(self)

    monkeypatch.setitem(ESTIMATORS, "toy", EstimatorKind(Spy, ToyOptions, "toy"))
    assert run_experiment(cfg, sink, setup_of(cfg)).status == "completed"
    ticks = sink.of(TickRecord)
    speeds = [float(np.linalg.norm(r.qd)) for r in ticks]
    assert JointSpeed in built[0].data and np.allclose(built[0].seen, speeds, atol=1e-12)
    th = np.array([r.theta_hat for r in ticks])
    truth = np.array([g.theta for g in sink.of(GroundTruth)])
    rel = np.linalg.norm(th - truth, axis=1) / np.linalg.norm(truth, axis=1)
    assert rel[-1] < 0.2 * rel[0]
