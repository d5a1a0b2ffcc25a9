"""The complementary feature filter (clhbvs/feature_filter.py, controller.feature_filter_s):
against an independent computation of its formula, its noise reduction, and in the loop."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import simulate, tiny_dict

from clhbvs.camera import D_from_theta, project, tag_facing_camera, theta_from_D
from clhbvs.config_io import build_config
from clhbvs.feature_filter import FeatureFilter
from clhbvs.frames import rotvec_to_matrix
from clhbvs.kinematics import Kinematics

DT = 1.0 / 30.0
K = np.array([[615.0, 0.0, 320.0], [0.0, 612.0, 240.0], [0.0, 0.0, 1.0]])
P_TAG = np.array([[0.0, 0.0, 0.0], [0.04, 0.0, 0.0], [0.04, 0.04, 0.0], [0.0, 0.04, 0.0]])
D_TRUE = np.hstack([tag_facing_camera(np.eye(3, 4)).T, [[0.02], [-0.03], [1.1]]])


def _kin(p: np.ndarray, rotvec: np.ndarray) -> Kinematics:
    R = rotvec_to_matrix(rotvec) @ tag_facing_camera(D_TRUE)
    return Kinematics(np.append(p, 1.0), np.zeros((4, 7)), np.zeros((3, 7)), R)


def _points(kin: Kinematics) -> np.ndarray:
    return np.array([kin.bx[:3] + kin.R_base_tag @ P for P in P_TAG])


def _update(f: FeatureFilter, pixels, D_hat, now: Kinematics, at_image: Kinematics):
    """The filter through K and D̂ with the corners of the nominal tag (the agent's default)."""
    return f.update(
        pixels, lambda X: project(K, D_hat, X)[0], at_image.corners(P_TAG), now.corners(P_TAG)
    )


def test_the_filtered_features_are_the_prediction_plus_the_weighted_mean_residual(rng):
    """p_f = π(D̂_now, X(q_now)) + Σ w_a (p_a − π(D̂_now, X(q_image,a))) / Σ w_a over the last n
    ticks, w = (1 − g)^age, recomputed with each tick's D̂ — computed here tick by tick with a
    plain loop, past the ring buffer's wrap (n = 24 ticks for τ = 0.2 s)."""
    tau = 0.2
    f = FeatureFilter(tau, DT)
    n, g = len(f.weights), DT / (tau + DT)
    assert n == 24
    theta = theta_from_D(D_TRUE)
    seen: list[tuple[np.ndarray, np.ndarray]] = []  # (pixels, corners at the image)
    for _ in range(3 * n + 5):
        now = _kin(rng.normal([0.3, 0.0, 0.0], 0.05), rng.normal(0.0, 0.1, 3))
        at_image = _kin(now.bx[:3] + rng.normal(0.0, 0.002, 3), rng.normal(0.0, 0.1, 3))
        D_hat = D_from_theta(theta * (1 + rng.normal(0.0, 0.01, 11)), D_TRUE[2, 3])
        pixels = rng.normal(320.0, 50.0, (4, 2))
        out = _update(f, pixels, D_hat, now, at_image)
        seen.append((pixels, _points(at_image)))
        num, den = np.zeros((4, 2)), 0.0
        for age, (p_a, X_a) in enumerate(reversed(seen[-n:])):
            w = (1.0 - g) ** age
            num += w * (p_a - project(K, D_hat, X_a)[0])
            den += w
        expected = project(K, D_hat, _points(now))[0] + num / den
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-9)


def test_a_still_tag_through_a_wrong_model_is_seen_exactly():
    """Noise-free pixels of a still tag: the residual is the model's whole error, so p_f is
    the true pixel however wrong D̂ is (here ±5 % in every parameter and 3 cm of depth)."""
    kin = _kin(np.array([0.3, 0.02, -0.01]), np.array([0.1, -0.05, 0.2]))
    p_true = project(K, D_TRUE, _points(kin))[0]
    signs = (-1.0) ** np.arange(11)
    D_hat = D_from_theta(theta_from_D(D_TRUE) * (1 + 0.05 * signs), D_TRUE[2, 3] + 0.03)
    assert np.abs(project(K, D_hat, _points(kin))[0] - p_true).max() > 3.0  # pixels off
    f = FeatureFilter(2.0, DT)
    for _ in range(5):
        np.testing.assert_allclose(_update(f, p_true, D_hat, kin, kin), p_true, atol=1e-9)


def test_white_pixel_noise_falls_to_the_filters_gain(rng):
    """With the model exact and the tag still, p_f − p is the weighted mean of the noise: its
    std is σ √Σw² / Σw (√(g/(2−g)) + 2 % for the window cut at 4 τ), measured over 300 filters × 8
    coordinates after a full window — 2400 draws, the std known to ±1.4 %."""
    tau, sigma = 0.5, 1.0
    kin = _kin(np.array([0.3, 0.0, 0.0]), np.zeros(3))
    p_true = project(K, D_TRUE, _points(kin))[0]
    errors = []
    for _ in range(300):
        f = FeatureFilter(tau, DT)
        for _ in range(len(f.weights)):
            out = _update(f, p_true + rng.normal(0.0, sigma, (4, 2)), D_TRUE, kin, kin)
        errors.append(out - p_true)
    w, g = f.weights, DT / (tau + DT)
    gain = np.sqrt(np.sum(w**2)) / np.sum(w)
    assert gain == pytest.approx(np.sqrt(g / (2 - g)), rel=0.025)  # the cut at 4 τ: + 2 %
    assert np.std(errors) == pytest.approx(sigma * gain, rel=0.05)  # 3.5 σ of the estimate


def test_the_predicted_reference_image_is_the_exact_one_through_the_true_camera():
    """The filter's reference image is π(K̂, D̂, the planned reference corners): through the
    true K and D (no lens, a tag as designed) it is the exact reference image the world took,
    so the planned corners are where that image was taken."""
    from conftest import setup_of

    d = tiny_dict()
    d["camera"]["distortion"] = [0.0] * 5
    d["trajectory"]["reference_image"] = "exact"
    setup = setup_of(build_config(d, "tiny"))
    world, lab = setup.world, setup.lab
    np.testing.assert_allclose(project(world.K, world.D, lab.P_ref_base)[0], lab.p_ref, atol=1e-9)


def _noise_effect(d: dict, after_s: float) -> float:
    """RMS over the ticks after ``after_s`` of how far the noise moved the true pixel of Q_e:
    the run at 1 px against the same run noise-free (the tracking lag cancels)."""
    from clhbvs.recording.records import GroundTruth

    p = []
    for noise in (1.0, 0.0):
        d["camera"]["pixel_noise_std_px"] = noise
        sink = simulate(build_config(d, "tiny"))[1]
        p.append(np.array([g.p_true[:2] for g in sink.of(GroundTruth) if g.t >= after_s]))
    return float(np.sqrt(np.mean(np.sum((p[0] - p[1]) ** 2, axis=1))))


@pytest.mark.system
def test_the_law_on_filtered_features_passes_on_a_fraction_of_the_pixel_noise():
    """6-s runs of kind ml: at 1 px the measured-pixel law moves the true pixel by twice the
    noise; with the filter from the start (τ = 2 s: its noise ≈ 0.1 px) by a small fraction
    once the model has had 3 s (0.18 px against 2.07)."""
    d = tiny_dict(kind="ml", ml_d34="estimate")
    off = _noise_effect(d, 3.0)
    d["controller"].update(feature_filter_s=2.0, feature_filter_from="start")
    on = _noise_effect(d, 3.0)
    assert off > 1.5  # the measured-pixel law passes the noise on, amplified
    assert on < 0.15 * off, (on, off)
