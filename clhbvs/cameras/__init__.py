"""Camera models behind one protocol (base.Camera) and one registry that the config, the run and
the calibration read. A new model is a module with a class that has ``observe``,
``set_extrinsics`` and ``reset``, plus one line in ``CAMERA_MODELS``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from clhbvs.cameras import ideal, rendered
from clhbvs.cameras.base import Camera, Observation, PinholeView, Shot, faces_camera, in_image
from clhbvs.cameras.rendered import SensorConfig
from clhbvs.options import (
    Degrees,
    FiniteFloat,
    NonNegFloat,
    Options,
    PosFloat,
    Position,
    StrictBool,
    Vec3,
)

__all__ = [
    "CAMERA_MODELS",
    "BumpConfig",
    "Camera",
    "CameraConfig",
    "CameraModel",
    "Observation",
    "PinholeView",
    "SensorConfig",
    "Shot",
    "faces_camera",
    "image_model",
    "in_image",
    "make_camera",
]


@dataclass(frozen=True)
class CameraModel:
    """``build(camera config, tag size, view, rng)``; ``images``: it forms frames (logged to
    /camera/image, blurred by an exposure, usable by the calibration procedure)."""

    build: Callable[..., Camera]
    images: bool
    label: str


CAMERA_MODELS: dict[str, CameraModel] = {
    "ideal": CameraModel(
        lambda c, size, view, rng: ideal.IdealCamera(view, c.pixel_noise_std_px, rng, c.readout_s),
        False,
        "exact projection + pixel noise",
    ),
    "rendered": CameraModel(
        lambda c, size, view, rng: rendered.build(
            c.sensor, c.supersample, c.background_gray, size, view, rng, c.readout_s, c.detector
        ),
        True,
        "rendered images, features detected",
    ),
}


def image_model() -> str:
    """The model a procedure that needs images uses (the first registered one that forms them)."""
    return next(name for name, m in CAMERA_MODELS.items() if m.images)


class BumpConfig(Options):
    """The camera is knocked at ``t_s``: its pose changes by a rotation and a translation."""

    t_s: NonNegFloat = Field(description="when the camera is knocked (s)")
    rotation_deg: Degrees = Field(
        [0.0, 0.0, 0.0], description="rotation vector of the knock, applied in {B} (°)"
    )
    translation_m: Position = Field(
        [0.0, 0.0, 0.0], description="displacement of the camera centre, in {B} (m)"
    )


MAX_IMAGE_SIDE_PX = 8192  # a 67-MP sensor; a rendered frame is 4× supersampled on each side


class CameraConfig(Options):
    """The camera: intrinsics, true placement, image model and its effects."""

    width_px: Annotated[int, Field(strict=True, gt=0, le=MAX_IMAGE_SIDE_PX)] = Field(
        640, description="image width (px)"
    )
    height_px: Annotated[int, Field(strict=True, gt=0, le=MAX_IMAGE_SIDE_PX)] = Field(
        480, description="image height (px)"
    )
    fps: PosFloat = Field(30.0, description="frame and control rate (Hz)")
    K: Annotated[list[Vec3], Field(min_length=3, max_length=3)] = Field(
        [[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]],
        description="the camera's own intrinsics [[fx, s, cx], [0, fy, cy], [0, 0, 1]] (px); "
        "the controller has K̂ (calibration.focal_error_rel, …)",
    )
    position_m: Position = Field(
        description="true camera centre in {B} (m); the simulator's, unknown to the controller"
    )
    look_at_m: Position = Field(
        description="a point on the true optical axis in {B} (m); image x stays horizontal"
    )
    model: Literal[tuple(CAMERA_MODELS)] = Field(  # type: ignore[valid-type]
        "ideal",
        description="ideal: exact projection + pixel_noise_std_px; rendered: images "
        "synthesised and the tag's corners detected in them (see sensor)",
    )
    pixel_noise_std_px: NonNegFloat = Field(
        0.0,
        description="ideal model: Gaussian noise on every feature coordinate (px), seeded; not "
        "used by the rendered model",
    )
    sensor: SensorConfig = Field(
        SensorConfig(), description="rendered model: the sensor's effects on the image"
    )
    supersample: Annotated[int, Field(strict=True, ge=1, le=8)] = Field(
        4, description="rendered model: anti-aliasing, samples per pixel side"
    )
    background_gray: Annotated[int, Field(strict=True, ge=0, le=255)] = Field(
        80, description="rendered model: grey level of the scene behind the tag (0–255)"
    )
    detector: Literal["clhbvs", "visp"] = Field(
        "clhbvs",
        description="rendered model: the tag detector — clhbvs (OpenCV ArUco + edge "
        "refinement) or visp (ViSP 3.5's vpDetectorAprilTag, `make visp`)",
    )
    log_images_every: Annotated[int, Field(strict=True, ge=0)] = Field(
        5, description="rendered model: log every n-th frame to the recordings (0: none)"
    )
    bump: BumpConfig | None = Field(
        None, description="beyond the paper: the camera is knocked during the run"
    )
    latency_s: Annotated[float, Field(strict=True, ge=0, le=1.0, allow_inf_nan=False)] = Field(
        0.0,
        description="time from an image's exposure to the control tick that uses it (s), "
        "rounded to a physics step; 0: the image of the tick's own instant",
    )
    distortion: Annotated[list[FiniteFloat], Field(min_length=5, max_length=5)] = Field(
        [0.0] * 5,
        description="the true lens, Brown–Conrady (k1, k2, p1, p2, k3) in OpenCV's order; the "
        "controller undistorts with its calibrated estimate (calibration.distortion_error_rel)",
    )
    timestamps: StrictBool = Field(
        True,
        description="the estimator pairs each image with the joint state at its exposure "
        "(image timestamps); false: with the tick's joint state, latency_s later",
    )

    readout_s: Annotated[float, Field(strict=True, ge=0, le=0.1, allow_inf_nan=False)] = Field(
        0.0,
        description="rolling shutter: the time from the first row's exposure to the last's (s); "
        "row v is exposed (v / (height − 1) − ½) · readout_s after the image's timestamp, so "
        "latency_s ≥ readout_s / 2 + sensor.exposure_s / 2; 0: a global shutter",
    )
    clock_offset_s: Annotated[float, Field(strict=True, ge=-0.1, le=0.1, allow_inf_nan=False)] = (
        Field(
            0.0,
            description="the camera's clock against the robot's: an image's timestamp reads its "
            "true exposure time + this (s), which the controller does not know",
        )
    )
    clock_drift_ppm: Annotated[
        float, Field(strict=True, ge=-1000, le=1000, allow_inf_nan=False)
    ] = Field(
        0.0,
        description="… and + this × 1e-6 × t: the camera's clock runs fast by this rate (ppm)",
    )

    @model_validator(mode="after")
    def _exposure(self) -> CameraConfig:
        e = self.sensor.exposure_s
        if e > 0 and not CAMERA_MODELS[self.model].images:
            forming = ", ".join(name for name, m in CAMERA_MODELS.items() if m.images)
            raise ValueError(
                f"sensor.exposure_s: only the {forming} model forms images to blur, not "
                f"{self.model}"
            )
        if e / 2 > self.latency_s + 1e-12:
            raise ValueError(
                f"sensor.exposure_s: an exposure of {e:g} s ends {e / 2:g} s after its "
                f"middle, which must not be after the tick: set latency_s ≥ {e / 2:g}"
            )
        end = e / 2 + self.readout_s / 2
        if self.readout_s and end > self.latency_s + 1e-12:
            raise ValueError(
                f"readout_s: the last row's exposure ends {end:g} s after the image's timestamp "
                f"(readout_s / 2 + sensor.exposure_s / 2), which must not be after the tick: "
                f"set latency_s ≥ {end:g}"
            )
        if (self.clock_offset_s or self.clock_drift_ppm) and not self.timestamps:
            raise ValueError(
                "clock_offset_s, clock_drift_ppm: images without timestamps (timestamps: false) "
                "have no clock to be off"
            )
        return self

    @field_validator("K")
    @classmethod
    def _check_K(cls, K: list[list[float]]) -> list[list[float]]:
        if K[2] != [0.0, 0.0, 1.0] or K[1][0] != 0.0 or K[0][0] <= 0 or K[1][1] <= 0:
            raise ValueError("K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
        if not all(1.0 <= f <= 1e6 for f in (K[0][0], K[1][1])):  # no lens images so
            raise ValueError(
                f"K: focal lengths fx = {K[0][0]:g}, fy = {K[1][1]:g} px: not in [1, 1e6]"
            )
        if not all(abs(v) <= 1e6 for v in (K[0][1], K[0][2], K[1][2])):
            raise ValueError("K: skew and principal point must be within ±1e6 px")
        return K


def make_camera(
    c: CameraConfig, tag_size_m: float, view: PinholeView, rng: np.random.Generator, model: str = ""
) -> Camera:
    """The camera of ``c.model`` (or ``model``) over ``view`` (the true camera and tag)."""
    return CAMERA_MODELS[model or c.model].build(c, tag_size_m, view, rng)
