"""Beyond the paper: the features the law is given, once the camera model has been learnt
(``controller.feature_filter_s``). A complementary filter: the pixels the learnt model predicts
from the joint reading (noise-free, no latency) plus the measured-minus-predicted residual
low-passed with time constant τ (the model's bias, slowly varying, without the pixel noise):

    p_f(t) = π(K̂, D̂, X(q(t))) + r̄(t),   r̄ ← r̄ + g (p − π(K̂, D̂, X(q_image)) − r̄),
    g = T / (τ + T),

X(q) the tag's corners from the controller's kinematics and the nominal tag, q_image the joint
reading paired with the image. An estimator that learns more than D (kind bundle: K, the
lens's k1 k2, the joint offsets, the tag's mount and size, the clock) gives its own projection
and corners instead (``learnt_camera``), so the prediction carries what it has learnt.

With the model exact the residual is the pixel noise and p_f is the true pixel plus noise
low-passed to a fraction √(g / (2 − g)) of its std; with a bias b(t), p_f − p = b − r̄ lags b
by ≈ τ ḃ. Either way the law (25) sees the true features plus a bounded error, so its convergence
argument holds with a bounded perturbation (its error converges to a ball whose size is set by
that error, not by the pixel noise). The estimator keeps the measured pixels: the prediction is
its own output, and feeding it back would bias it.

The reference image the homography is taken against is predicted too (agent.py): π(K̂, D̂, the
planned reference corners). Measured once, its noise (σ/√n for n frames) would bias R̃ and α for
the whole run; predicted, both images carry the same model error, which the relative rotation
largely cancels.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

WINDOW_TIME_CONSTANTS = 4.0  # the residual's mean reaches back 4 τ (the older weights < 2 %)
MAX_WINDOW_TICKS = 2400  # … and at most this many ticks (80 s at 30 Hz): a bounded cost a tick


class FeatureFilter:
    """p_f from the measured pixels and the learnt model (module docstring). r̄ is the
    exponentially weighted mean, weights (1 − g)^age, of the residuals of the last ticks
    recomputed with the current projection (the corners as the kinematics had them are kept):
    a step of the estimator moves r̄ as it moves the prediction at every kept configuration,
    so the filter averages the pixel noise, not the estimator's history. Cost a tick: one
    projection of the kept corners (≤ MAX_WINDOW_TICKS × 4)."""

    def __init__(self, tau_s: float, dt: float):
        g = dt / (tau_s + dt)
        n = int(min(MAX_WINDOW_TICKS, max(1, np.ceil(WINDOW_TIME_CONSTANTS * tau_s / dt))))
        self.weights = (1.0 - g) ** np.arange(n)[::-1]  # oldest first, the newest 1
        self.pixels = np.zeros((n, 4, 2))
        self.points = np.zeros((n, 4, 3))
        self.count = 0  # ticks kept (≤ n); the newest at index count − 1 … then a ring
        self.head = 0  # the next slot

    def update(
        self,
        pixels: np.ndarray,
        project: Callable[[np.ndarray], np.ndarray],
        X_image: np.ndarray,
        X_now: np.ndarray,
    ) -> np.ndarray:
        """p_f (4, 2) of this tick from the measured pixels (4, 2), the learnt projection of
        points in {B} (N, 3) → (N, 2), and the tag's corners (4, 3) where the image saw them
        and now, by the learnt kinematics."""
        n = len(self.weights)
        self.pixels[self.head] = pixels
        self.points[self.head] = X_image
        self.head = (self.head + 1) % n
        self.count = min(self.count + 1, n)
        order = (np.arange(self.head - self.count, self.head)) % n  # oldest first
        X = self.points[order].reshape(-1, 3)
        r = self.pixels[order] - project(X).reshape(-1, 4, 2)
        w = self.weights[n - self.count :]
        residual = np.tensordot(w, r, axes=1) / w.sum()
        return project(X_now) + residual
