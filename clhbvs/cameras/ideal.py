"""The ideal camera model: exact pinhole projection with the true K, D (and lens) plus seeded
Gaussian pixel noise (``camera.pixel_noise_std_px``); with a rolling shutter each corner is where
the tag was when its row was exposed (``camera.readout_s``)."""

from __future__ import annotations

import numpy as np

from clhbvs.cameras.base import (
    Observation,
    OnView,
    PinholeView,
    PoseAt,
    Shot,
    faces_camera,
    in_image,
    rolling_truth,
)


class IdealCamera(OnView):
    def __init__(
        self, view: PinholeView, noise_std_px: float, rng: np.random.Generator, readout_s=0.0
    ):
        self.view, self.sigma, self.rng, self.readout = view, noise_std_px, rng, readout_s

    def observe(
        self,
        p_base: np.ndarray,
        R_base_tag: np.ndarray,
        motion: list | None = None,
        pose_at: PoseAt | None = None,
    ) -> Shot:
        v = self.view
        if self.readout and pose_at is not None:
            pix, z = rolling_truth(v, p_base, R_base_tag, pose_at, self.readout)
        else:
            pix, z = v.truth(p_base, R_base_tag)
        if not in_image(pix, z, v.w, v.h):
            return Shot(Observation(None, reason="out of the image"), pix, z)
        if not faces_camera(v.D, p_base, R_base_tag):
            return Shot(Observation(None, reason="facing away"), pix, z)
        noisy = pix + self.rng.normal(0.0, self.sigma, pix.shape) if self.sigma > 0 else pix
        return Shot(Observation(noisy), pix, z)
