"""Camera models as the controller sees them, behind one protocol and one registry.

``observe`` returns the four feature pixels Q_1..Q_4 or None when the target is lost (out of
view, facing away, not detected, dropped frame); never NaN. ``set_extrinsics`` moves the camera
(the bump). A new model is a class with those two methods plus one line in ``CAMERA_MODELS``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import cv2
import numpy as np

from clhbvs.camera import project
from clhbvs.vision.detect import TagDetector
from clhbvs.vision.render import (
    Renderer,
    SensorModel,
    apply_sensor,
    distortion_maps,
    through_lens,
)
from clhbvs.vision.tag import make_texture

if TYPE_CHECKING:
    from clhbvs.config import ExperimentConfig
    from clhbvs.setup import Setup


@dataclass(frozen=True)
class Observation:
    pixels: np.ndarray | None  # (4, 2) measured, or None if lost
    pixels_true: np.ndarray  # (4, 2) noise-free projection (ground truth)
    depths_true: np.ndarray  # (4,)
    image: np.ndarray | None = None  # the frame (rendered model)
    reason: str = ""  # why the target is lost

    def through(self, f) -> Observation:
        """The observation with ``f`` applied to its measured and true pixels."""
        pixels = None if self.pixels is None else f(self.pixels)
        return Observation(pixels, f(self.pixels_true), self.depths_true, self.image, self.reason)

    def lost(self, reason: str) -> Observation:
        """The same frame with the target declared lost."""
        return Observation(None, self.pixels_true, self.depths_true, self.image, reason)


class Camera(Protocol):
    D: np.ndarray  # true extrinsics [R_cam_base, t_cam_base] (3, 4), read-only outside

    def observe(self, p_base: np.ndarray, R_base_tag: np.ndarray, motion=None) -> Observation:
        """The tag at (p_base, R_base_tag) at the image's timestamp; ``motion``: its poses over
        the exposure [(p, R), …] for a model that forms images (motion blur)."""
        ...

    def set_extrinsics(self, D: np.ndarray) -> None: ...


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


class PinholeView:
    """Where the tag's points fall in the true camera: the ground truth every model shares.
    K is the camera's own pinhole; ``lens`` (if any) distorts the raw image."""

    def __init__(self, K, D, P_tag, width, height, lens=None):
        self.K, self.D, self.P_tag, self.w, self.h = K, D, P_tag, width, height
        self.lens = lens

    def truth(self, p_base, R_base_tag) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free raw-image pixels (4, 2) and depths (4,) of the tag's points."""
        pix, z = project(self.K, self.D, p_base + self.P_tag @ R_base_tag.T)
        return (pix if self.lens is None else self.lens.raw(pix)), z


class _OnView:
    """A camera model over a PinholeView: the true extrinsics are the view's."""

    view: PinholeView

    @property
    def D(self) -> np.ndarray:
        return self.view.D

    def set_extrinsics(self, D: np.ndarray) -> None:
        self.view.D = D


class IdealCamera(_OnView):
    """Exact pinhole projection with the true K, D plus seeded Gaussian pixel noise."""

    def __init__(self, view: PinholeView, noise_std_px: float, rng: np.random.Generator):
        self.view, self.sigma, self.rng = view, noise_std_px, rng

    def observe(self, p_base: np.ndarray, R_base_tag: np.ndarray, motion=None) -> Observation:
        v = self.view
        pix, z = v.truth(p_base, R_base_tag)
        if not in_image(pix, z, v.w, v.h):
            return Observation(None, pix, z, reason="out of the image")
        if not faces_camera(v.D, p_base, R_base_tag):
            return Observation(None, pix, z, reason="facing away")
        noisy = pix + self.rng.normal(0.0, self.sigma, pix.shape) if self.sigma > 0 else pix
        return Observation(noisy, pix, z)


class RenderedCamera(_OnView):
    """Each frame synthesised from the tag texture, features detected in it (OpenCV ArUco)."""

    def __init__(self, view: PinholeView, renderer, detector, sensor, rng, lens_maps=None):
        self.view, self.rng = view, rng
        self.renderer, self.detector, self.sensor = renderer, detector, sensor
        self.lens_maps = lens_maps  # distortion_maps of the true lens, or None

    def forget_track(self) -> None:
        """The next frame is searched whole (unrelated static poses, as in a calibration)."""
        self.detector.reset()

    def observe(self, p_base: np.ndarray, R_base_tag: np.ndarray, motion=None) -> Observation:
        D = self.view.D
        pix, z = self.view.truth(p_base, R_base_tag)
        poses = motion or [(p_base, R_base_tag)]
        frames = [self.renderer.render(D[:, :3] @ R, D[:, :3] @ p + D[:, 3]) for p, R in poses]
        frame = frames[0] if len(frames) == 1 else exposed(frames)
        if self.lens_maps is not None:  # the optics, before the sensor's effects
            frame = through_lens(frame, self.lens_maps, self.renderer.background[0, 0])
        frame = apply_sensor(frame, self.sensor, self.rng)
        if frame is None:
            return Observation(None, pix, z, reason="frame dropped")
        found = self.detector.detect(frame)
        if found is None:
            return Observation(None, pix, z, frame, reason="tag not detected")
        return Observation(found, pix, z, frame)


def exposed(frames: list[np.ndarray]) -> np.ndarray:
    """A frame exposed while the scene moved: the mean of the instants' frames (uint8)."""
    return (np.mean(np.asarray(frames, np.float32), axis=0) + 0.5).astype(np.uint8)


def _ideal(cfg: ExperimentConfig, view: PinholeView, rng) -> IdealCamera:
    return IdealCamera(view, cfg.camera.pixel_noise_std_px, rng)


def _rendered(cfg: ExperimentConfig, view: PinholeView, rng) -> RenderedCamera:
    c, s = cfg.camera, cfg.camera.sensor
    texture = make_texture(cfg.robot.tag.size_m)
    renderer = Renderer(view.K, c.width_px, c.height_px, texture, c.supersample, c.background_gray)
    sensor = SensorModel(
        s.noise_std_gray, s.blur_sigma_px, s.gain, s.drop_probability, s.jpeg_quality
    )
    maps = None
    if view.lens is not None and any(view.lens.dist_true):
        maps = distortion_maps(view.K, view.lens.dist_true, c.width_px, c.height_px)
    return RenderedCamera(view, renderer, TagDetector(), sensor, rng, maps)


# camera.model → builder; the config's literal reads this table
CAMERA_MODELS: dict[str, Callable[..., Camera]] = {"ideal": _ideal, "rendered": _rendered}


def make_camera(
    cfg: ExperimentConfig, S: Setup, rng: np.random.Generator, model: str = ""
) -> Camera:
    """The camera of ``cfg.camera.model`` (or ``model``) at the true extrinsics of ``S``."""
    c = cfg.camera
    view = PinholeView(S.K_true, S.D_true, S.P_tag, c.width_px, c.height_px, S.lens)
    return CAMERA_MODELS[model or c.model](cfg, view, rng)


def encode_image(img: np.ndarray, fmt: str = "jpeg", quality: int = 80) -> bytes:
    if fmt == "png":
        ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    else:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("image encoding failed")
    return buf.tobytes()
