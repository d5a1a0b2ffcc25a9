"""The rendered camera model: each frame synthesised from the tag texture through the true
lens and the sensor's effects, the features detected in it (OpenCV ArUco + edge refinement).

The image modules (OpenCV) are imported when a rendered camera is built, not with the config.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from clhbvs.camera import undistort
from clhbvs.cameras.base import Observation, OnView, PinholeView, Shot
from clhbvs.options import NonNegFloat, Options, PosFloat


class SensorConfig(Options):
    """Sensor effects of the rendered camera (seeded by ``seed``)."""

    noise_std_gray: NonNegFloat = Field(
        2.0, description="Gaussian image noise (grey levels of 255)"
    )
    blur_sigma_px: NonNegFloat = Field(0.0, description="Gaussian optical blur (px)")
    gain: PosFloat = Field(1.0, description="exposure/gain multiplier of the image")
    drop_probability: Annotated[float, Field(strict=True, ge=0, lt=1, allow_inf_nan=False)] = Field(
        0.0, description="probability that a frame is lost (0 ≤ p < 1)"
    )
    exposure_s: Annotated[float, Field(strict=True, ge=0, le=0.1, allow_inf_nan=False)] = Field(
        0.0,
        description="exposure time (s): the frame integrates the moving tag over it (motion "
        "blur); the image is stamped at its middle, so latency_s ≥ exposure_s / 2. Assumed for "
        "lab.yaml: 8 ms, an auto-exposed indoor frame",
    )
    jpeg_quality: Annotated[int, Field(strict=True, ge=0, le=100)] = Field(
        0,
        description="JPEG quality of the stream (USB cameras send MJPEG at 30 fps; UVC drivers' "
        "default quality is typically 80–95); 0: raw frames",
    )


class RenderedCamera(OnView):
    def __init__(self, view: PinholeView, renderer, detector, sensor, rng, lens_maps=None):
        self.view, self.rng = view, rng
        self.renderer, self.detector, self.sensor = renderer, detector, sensor
        self.lens_maps = lens_maps  # distortion maps of the true lens, or None

    def reset(self) -> None:
        """The next frame is searched whole (unrelated static poses, as in a calibration)."""
        self.detector.reset()

    def observe(
        self, p_base: np.ndarray, R_base_tag: np.ndarray, motion: list | None = None
    ) -> Shot:
        from clhbvs.vision.render import apply_sensor, through_lens

        D = self.view.D
        pix, z = self.view.truth(p_base, R_base_tag)
        poses = motion or [(p_base, R_base_tag)]
        frames = [self.renderer.render(D[:, :3] @ R, D[:, :3] @ p + D[:, 3]) for p, R in poses]
        frame = frames[0] if len(frames) == 1 else exposed(frames)
        if self.lens_maps is not None:  # the optics, before the sensor's effects
            frame = through_lens(frame, self.lens_maps, self.renderer.background[0, 0])
        frame = apply_sensor(frame, self.sensor, self.rng)
        if frame is None:
            return Shot(Observation(None, reason="frame dropped"), pix, z)
        found = self.detector.detect(frame)
        if found is None:
            return Shot(Observation(None, frame, reason="tag not detected"), pix, z)
        return Shot(Observation(found, frame), pix, z)


def exposed(frames: list[np.ndarray]) -> np.ndarray:
    """A frame exposed while the scene moved: the mean of the instants' frames (uint8)."""
    return (np.mean(np.asarray(frames, np.float32), axis=0) + 0.5).astype(np.uint8)


def build(
    s: SensorConfig, supersample: int, background: int, tag_size_m: float, view: PinholeView, rng
) -> RenderedCamera:
    """The camera over ``view`` with the sensor ``s``, ``supersample`` samples per pixel side
    and a scene of grey level ``background`` behind the tag of side ``tag_size_m``."""
    from clhbvs.vision.detect import TagDetector
    from clhbvs.vision.render import Renderer, SensorModel, distortion_maps
    from clhbvs.vision.tag import make_texture

    texture = make_texture(tag_size_m)
    renderer = Renderer(view.K, view.w, view.h, texture, supersample, background)
    sensor = SensorModel(
        s.noise_std_gray, s.blur_sigma_px, s.gain, s.drop_probability, s.jpeg_quality
    )
    maps = None
    if view.lens:
        K, dist = view.K, view.dist
        maps = distortion_maps(lambda pix: undistort(K, dist, pix), view.w, view.h)
    return RenderedCamera(view, renderer, TagDetector(), sensor, rng, maps)
