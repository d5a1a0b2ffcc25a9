"""Beyond the paper: the excitation-triggered window, metric scale recovery, change detection."""

import numpy as np
from conftest import estimator, learning_data

from clhbvs.camera import (
    Phi,
    bumped_extrinsics,
    camera_centre,
    look_at_extrinsics,
    project,
    regressor_y,
    theta_from_D,
)
from clhbvs.change import ChangeDetector

K = np.array([[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]])
D = look_at_extrinsics([1.808, 0.131, 0.726], [0.32, -0.05, 0.675])
THETA, D34 = theta_from_D(D), D[2, 3]
DT = 1 / 30


def sample(P, d34=D34):
    pix, _ = project(K, D, P[None])
    p, bx = np.array([pix[0, 0], pix[0, 1], 1.0]), np.append(P, 1.0)
    return Phi(K, p, bx), regressor_y(K, p, bx, d34)


def line(t):  # Q_e on a straight line: no interval excitation
    return np.array([0.35, -0.15, 0.5]) + 0.004 * t * np.array([1.0, 2.0, 1.5])


def wiggle(t):  # genuinely 3-D motion
    return np.array(
        [
            0.35 + 0.1 * np.sin(0.9 * t),
            -0.1 + 0.12 * np.sin(1.3 * t + 1),
            0.5 + 0.1 * np.sin(1.1 * t + 2),
        ]
    )


def run(window, motion, n=1800, **kw):
    est = estimator("composite", THETA * 1.3 + 0.05, kw.pop("d34", D34), DT, window=window, **kw)
    for k in range(n):
        t = k * DT
        Phi_k, y_k = sample(motion(t), est.d34)  # y uses the d34 it believes
        est.step(t, learning_data(Phi_k, y_k))
    return est


def test_excitation_window_waits_for_the_data():
    motion = lambda t: line(t) if t < 25 else wiggle(t)  # noqa: E731
    at_t_e = run("at_t_e", motion, n=2400)
    waiting = run("excitation", motion, n=2400, sigma=10.0)
    assert at_t_e.window.t_frozen == 25.0 and at_t_e.psi_min_eig < 1.0
    assert waiting.window.t_frozen > 25.0 and waiting.psi_min_eig >= 10.0
    err = lambda e: np.linalg.norm(e.theta_hat - THETA) / np.linalg.norm(THETA)  # noqa: E731
    assert err(waiting) < 1e-6 < 0.01 < err(at_t_e)
    assert any(ev[1] == "learning_window_frozen" and "σ" in ev[2] for ev in waiting.events)


def test_excitation_window_timeout():
    est = run("excitation", line, n=600, sigma=10.0, window_timeout_s=10.0)
    assert est.window.frozen and abs(est.window.t_frozen - 10.0) < 2 * DT
    assert "timeout" in est.events[-1][2]


def test_scale_recovery_fixes_d34():
    """(8) is homogeneous: with d34 5 % off, θ̂ → 1.05 θ; the rotation block restores scale."""
    plain = run("at_t_e", wiggle, n=1500, d34=1.05 * D34)
    assert np.allclose(plain.theta_hat, 1.05 * THETA, rtol=1e-6, atol=1e-7)
    est = run("at_t_e", wiggle, n=1500, d34=1.05 * D34, scale_recovery=True, scale_delay_s=5.0)
    assert np.allclose(est.theta_hat, THETA, atol=1e-7) and abs(est.d34 - D34) < 1e-7
    assert [e[1] for e in est.events].count("scale_recovered") == 1


def test_change_detector_ignores_noise_and_sees_a_bump(rng):
    det = ChangeDetector(DT)
    t_frozen = 0.0
    alarms = [
        det.update(k * DT, t_frozen, float(np.sum(rng.normal(0, 0.3, 2) ** 2)))
        for k in range(30 * 60)
    ]
    assert not any(alarms)  # a minute of noise alone
    hits = [
        det.update(60 + k * DT, t_frozen, float(np.sum(rng.normal(3.0, 0.3, 2) ** 2)))
        for k in range(60)
    ]
    assert any(hits) and hits.index(True) < 40  # seen within about a second


def test_bumped_extrinsics_moves_the_camera_centre():
    D2 = bumped_extrinsics(D, [0.0, 0.0, 0.0], [0.01, 0.02, 0.03])
    c1, c2 = camera_centre(D), camera_centre(D2)
    assert np.allclose(c2 - c1, [0.01, 0.02, 0.03]) and np.allclose(D2[:, :3], D[:, :3])
    D3 = bumped_extrinsics(D, [0.0, 0.0, 2.0], [0, 0, 0])
    assert np.isclose(np.rad2deg(np.arccos((np.trace(D3[:, :3] @ D[:, :3].T) - 1) / 2)), 2.0)
