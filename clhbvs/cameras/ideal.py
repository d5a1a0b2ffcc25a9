"""The ideal camera model: exact pinhole projection with the true K, D plus seeded Gaussian
pixel noise (``camera.pixel_noise_std_px``)."""

from __future__ import annotations

import numpy as np

from clhbvs.cameras.base import Observation, OnView, PinholeView, Shot, faces_camera, in_image


class IdealCamera(OnView):
    def __init__(self, view: PinholeView, noise_std_px: float, rng: np.random.Generator):
        self.view, self.sigma, self.rng = view, noise_std_px, rng

    def observe(
        self, p_base: np.ndarray, R_base_tag: np.ndarray, motion: list | None = None
    ) -> Shot:
        v = self.view
        pix, z = v.truth(p_base, R_base_tag)
        if not in_image(pix, z, v.w, v.h):
            return Shot(Observation(None, reason="out of the image"), pix, z)
        if not faces_camera(v.D, p_base, R_base_tag):
            return Shot(Observation(None, reason="facing away"), pix, z)
        noisy = pix + self.rng.normal(0.0, self.sigma, pix.shape) if self.sigma > 0 else pix
        return Shot(Observation(noisy), pix, z)
