"""Synthesised camera frames: an exact projective warp of the plate texture, supersampled.

Pixel convention (OpenCV's): the centre of pixel (i, j) is at u = i, v = j. With supersampling
factor S, a fine pixel centre x_f maps to u = (x_f + ½)/S − ½, i.e. x_f = S(u + ½) − ½.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from clhbvs.vision.tag import TagTexture


@dataclass(frozen=True)
class SensorModel:
    """Seeded sensor effects applied to each frame."""

    noise_std: float = 0.0  # Gaussian noise, grey levels (0–255)
    blur_sigma_px: float = 0.0  # Gaussian blur
    gain: float = 1.0  # exposure/gain multiplier
    drop_probability: float = 0.0  # a frame is lost with this probability
    jpeg_quality: int = 0  # the frame goes through JPEG at this quality (1–100); 0: raw


class Renderer:
    def __init__(
        self,
        K: np.ndarray,
        width: int,
        height: int,
        texture: TagTexture,
        supersample: int = 4,
        background: int = 80,
    ):
        self.K = np.asarray(K, float)
        self.w, self.h, self.S = width, height, supersample
        self.tex = texture
        self.background = np.full((height, width), background, np.uint8)
        N = texture.image.shape[0]
        self._tex_corners = np.array(
            [[-0.5, -0.5, 1], [N - 0.5, -0.5, 1], [N - 0.5, N - 0.5, 1], [-0.5, N - 0.5, 1]]
        ).T

    def image_homography(self, R_cam_tag: np.ndarray, t_cam_tag: np.ndarray) -> np.ndarray:
        """H mapping texel coordinates to image pixels: p ∝ K [r1 r2 t] A [c, r, 1]ᵀ."""
        P = np.column_stack([R_cam_tag[:, 0], R_cam_tag[:, 1], t_cam_tag])
        return self.K @ P @ self.tex.A_plate_texel

    def footprint(self, H: np.ndarray) -> tuple[int, int, int, int] | None:
        """The pixels (x0, y0, x1, y1; ends excluded) the plate can touch through ``H`` (None:
        none, or the plate's plane crosses behind the camera)."""
        c = H @ self._tex_corners
        if np.any(c[2] <= 1e-6):
            return None
        uv = c[:2] / c[2]
        x0, y0 = np.floor(uv.min(axis=1)).astype(int) - 1
        x1, y1 = np.ceil(uv.max(axis=1)).astype(int) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, self.w), min(y1, self.h)
        return None if x1 <= x0 or y1 <= y0 else (int(x0), int(y0), int(x1), int(y1))

    def render(self, R_cam_tag: np.ndarray, t_cam_tag: np.ndarray) -> np.ndarray:
        """The noise-free frame (height, width) uint8."""
        img = self.background.copy()
        H = self.image_homography(R_cam_tag, t_cam_tag)
        box = self.footprint(H)
        if box is None:
            return img
        x0, y0, x1, y1 = box
        S = self.S
        M = np.array([[S, 0.0, S * (0.5 - x0) - 0.5], [0.0, S, S * (0.5 - y0) - 0.5], [0, 0, 1]])
        fine_bg = np.repeat(np.repeat(img[y0:y1, x0:x1], S, axis=0), S, axis=1)
        fine = cv2.warpPerspective(
            self.tex.image,
            M @ H,
            (fine_bg.shape[1], fine_bg.shape[0]),
            dst=fine_bg,
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_TRANSPARENT,
        )
        img[y0:y1, x0:x1] = cv2.resize(fine, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
        return img


def distortion_maps(
    undistort: Callable[[np.ndarray], np.ndarray], width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """cv2.remap maps that turn a pinhole frame into the frame a lens forms: raw pixel (u, v)
    takes the pinhole image at ``undistort``((u, v)) (pixels (N, 2) → (N, 2))."""
    u, v = np.meshgrid(np.arange(width, dtype=float), np.arange(height, dtype=float))
    src = undistort(np.c_[u.ravel(), v.ravel()])
    return (
        src[:, 0].reshape(height, width).astype(np.float32),
        src[:, 1].reshape(height, width).astype(np.float32),
    )


def through_lens(img: np.ndarray, maps, background: int) -> np.ndarray:
    """The pinhole frame as the lens forms it (maps from distortion_maps)."""
    return cv2.remap(
        img,
        maps[0],
        maps[1],
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=int(background),
    )


@lru_cache(maxsize=1)
def _normal_table() -> np.ndarray:
    """Inverse normal CDF at the 65 536 mid-quantiles (a constant table, float32)."""
    from scipy.special import ndtri

    return ndtri((np.arange(65536) + 0.5) / 65536).astype(np.float32)


def standard_normal_image(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Gaussian noise by inverse-CDF lookup of 16-bit uniforms: exact to the 1/65 536 quantile
    (tails clipped at 4.3 σ), ≈ 3× faster than ``rng.standard_normal`` for a full frame."""
    idx = np.frombuffer(rng.bytes(2 * shape[0] * shape[1]), dtype=np.uint16).reshape(shape)
    return _normal_table()[idx]


def apply_sensor(
    img: np.ndarray, sensor: SensorModel, rng: np.random.Generator
) -> np.ndarray | None:
    """Blur, gain, noise and JPEG compression (in that order), or None for a dropped frame."""
    if sensor.drop_probability > 0 and rng.random() < sensor.drop_probability:
        return None
    if sensor.blur_sigma_px == 0 and sensor.gain == 1.0 and sensor.noise_std == 0:
        return jpeg(img, sensor.jpeg_quality)
    out: np.ndarray = img.astype(np.float32)
    if sensor.blur_sigma_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), sensor.blur_sigma_px)
    if sensor.gain != 1.0:
        out *= sensor.gain
    if sensor.noise_std > 0:
        out += standard_normal_image(rng, out.shape) * np.float32(sensor.noise_std)
    return jpeg(np.clip(out + 0.5, 0, 255).astype(np.uint8), sensor.jpeg_quality)


def jpeg(img: np.ndarray, quality: int) -> np.ndarray:
    """The frame as the host receives it from a camera streaming JPEG (MJPEG) at ``quality``;
    0 leaves it raw."""
    if quality <= 0:
        return img
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    out = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
    if out is None:
        raise RuntimeError("JPEG decoding failed")
    return out


def encode_image(img: np.ndarray, fmt: str = "jpeg", quality: int = 80) -> bytes:
    """A frame encoded for the logs (JPEG, or PNG at fast compression)."""
    if fmt == "png":
        ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    else:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("image encoding failed")
    return buf.tobytes()
