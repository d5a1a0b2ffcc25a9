"""The camera as the controller sees it: ideal projection, or rendered image + detection.

``observe`` returns the four feature pixels Q_1..Q_4 or None when the target is lost (out of
view, facing away, not detected, dropped frame); never NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from clhbvs.camera import project


@dataclass(frozen=True)
class Observation:
    pixels: np.ndarray | None  # (4, 2) measured, or None if lost
    pixels_true: np.ndarray  # (4, 2) noise-free projection (ground truth)
    depths_true: np.ndarray  # (4,)
    image: np.ndarray | None = None  # the frame (rendered model)
    reason: str = ""  # why the target is lost


def in_image(pix: np.ndarray, z: np.ndarray, width: int, height: int, margin: float = 2.0) -> bool:
    return bool(
        np.all(z > 0)
        and np.all(pix >= margin)
        and np.all(pix[:, 0] <= width - 1 - margin)
        and np.all(pix[:, 1] <= height - 1 - margin)
    )


def faces_camera(D: np.ndarray, p_base: np.ndarray, R_base_tag: np.ndarray) -> bool:
    """The tag's front (its +z normal) is turned towards the camera, by more than ≈ 6°."""
    n_cam = D[:, :3] @ R_base_tag[:, 2]
    X = D[:, :3] @ p_base + D[:, 3]
    return bool(n_cam @ X < -0.1 * np.linalg.norm(X))


class IdealCamera:
    """Exact pinhole projection with the true K, D plus seeded Gaussian pixel noise."""

    def __init__(self, K, D, P_tag, width, height, noise_std_px, rng):
        self.K, self.D, self.P_tag = K, D, P_tag
        self.w, self.h, self.sigma, self.rng = width, height, noise_std_px, rng

    def _truth(self, p_base, R_base_tag):
        return project(self.K, self.D, p_base + self.P_tag @ R_base_tag.T)

    def observe(self, p_base: np.ndarray, R_base_tag: np.ndarray) -> Observation:
        pix, z = self._truth(p_base, R_base_tag)
        if not in_image(pix, z, self.w, self.h):
            return Observation(None, pix, z, reason="out of the image")
        if not faces_camera(self.D, p_base, R_base_tag):
            return Observation(None, pix, z, reason="facing away")
        noisy = pix + self.rng.normal(0.0, self.sigma, pix.shape) if self.sigma > 0 else pix
        return Observation(noisy, pix, z)


class RenderedCamera(IdealCamera):
    """Each frame synthesised from the tag texture, features detected in it (OpenCV ArUco)."""

    def __init__(self, K, D, P_tag, width, height, rng, renderer, detector, sensor):
        super().__init__(K, D, P_tag, width, height, 0.0, rng)
        self.renderer, self.detector, self.sensor = renderer, detector, sensor

    def observe(self, p_base: np.ndarray, R_base_tag: np.ndarray) -> Observation:
        from clhbvs.vision.render import apply_sensor

        pix, z = self._truth(p_base, R_base_tag)
        R_cam_tag = self.D[:, :3] @ R_base_tag
        t_cam_tag = self.D[:, :3] @ p_base + self.D[:, 3]
        frame = self.renderer.render(R_cam_tag, t_cam_tag)
        frame = apply_sensor(frame, self.sensor, self.rng)
        if frame is None:
            return Observation(None, pix, z, reason="frame dropped")
        found = self.detector.detect(frame)
        if found is None:
            return Observation(None, pix, z, frame, reason="tag not detected")
        return Observation(found, pix, z, frame)


def encode_image(img: np.ndarray, fmt: str = "jpeg", quality: int = 80) -> bytes:
    if fmt == "png":
        ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    else:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("image encoding failed")
    return buf.tobytes()
