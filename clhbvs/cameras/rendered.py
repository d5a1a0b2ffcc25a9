"""The rendered camera model: each frame synthesised from the tag texture through the true
lens and the sensor's effects, the features detected in it (ours: OpenCV ArUco + edge
refinement; or ViSP's AprilTag detector, camera.detector).

The image modules (OpenCV) are imported when a rendered camera is built, not with the config.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from clhbvs.camera import distort, undistort
from clhbvs.cameras.base import (
    Observation,
    OnView,
    PinholeView,
    PoseAt,
    Shot,
    rolling_truth,
    row_time,
)
from clhbvs.options import NonNegFloat, Options, PosFloat


class SensorConfig(Options):
    """Sensor effects of the rendered camera (seeded by ``seed``)."""

    noise_std_gray: NonNegFloat = Field(
        2.0, description="Gaussian image noise (grey levels of 255)"
    )
    blur_sigma_px: Annotated[float, Field(strict=True, ge=0, le=50, allow_inf_nan=False)] = Field(
        0.0,
        description="Gaussian optical blur (px), ≤ 50: from 8 px the paper's ≈ 80-px tag is no "
        "longer found (measured), and 50 px bounds a frame's blur at ≈ 30 ms",
    )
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


ROLLING_SAMPLES = 13  # renders a rolling-shutter frame is blended from, over readout + exposure
WINDOW_POINTS = 8  # points that average a row's exposure window over the blend
ROW_STEP = 1 / 16  # px: a row's time read from a table at this spacing (readout / h / 16 apart)


class RenderedCamera(OnView):
    def __init__(
        self, view: PinholeView, renderer, detector, sensor, rng, lens_maps=None, readout=(0, 0)
    ):
        """``readout``: (the rolling shutter's readout time, the exposure time) (s)."""
        self.view, self.rng = view, rng
        self.renderer, self.detector, self.sensor = renderer, detector, sensor
        self.lens_maps = lens_maps  # distortion maps of the true lens, or None
        self.readout_s, self.exposure_s = readout
        self._rows: np.ndarray | None = None  # the sensor row of each pinhole pixel (lazy)

    def reset(self) -> None:
        """The next frame is searched whole (unrelated static poses, as in a calibration)."""
        self.detector.reset()

    def observe(
        self,
        p_base: np.ndarray,
        R_base_tag: np.ndarray,
        motion: list | None = None,
        pose_at: PoseAt | None = None,
    ) -> Shot:
        from clhbvs.vision.render import apply_sensor

        if self.readout_s and pose_at is not None:
            pix, z = rolling_truth(self.view, p_base, R_base_tag, pose_at, self.readout_s)
            optical = self._rolling(pose_at)
        else:
            pix, z = self.view.truth(p_base, R_base_tag)
            poses = motion or [(p_base, R_base_tag)]
            frames = [self._render(p, R) for p, R in poses]
            optical = self._lens(frames[0] if len(frames) == 1 else exposed(frames))
        frame = apply_sensor(optical, self.sensor, self.rng)
        if frame is None:
            return Shot(Observation(None, reason="frame dropped"), pix, z)
        found = self.detector.detect(frame)
        if found is None:
            return Shot(Observation(None, frame, reason="tag not detected"), pix, z)
        return Shot(Observation(found, frame), pix, z)

    def _render(self, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        D = self.view.D
        return self.renderer.render(D[:, :3] @ R, D[:, :3] @ p + D[:, 3])

    def _lens(self, frame: np.ndarray) -> np.ndarray:
        """The optics, before the sensor's effects."""
        from clhbvs.vision.render import through_lens

        if self.lens_maps is None:
            return frame
        return through_lens(frame, self.lens_maps, self.renderer.background[0, 0])

    def _rolling(self, pose_at: PoseAt) -> np.ndarray:
        """A rolling-shutter frame: renders of the scene at instants τ_j spread over readout +
        exposure, each pixel the mean over its sensor row's exposure window [t_v − E/2,
        t_v + E/2] of the linear interpolation in time between them (the row through the lens:
        where the pixel lands on the sensor). Blended where the plate is in some render (the
        renders agree elsewhere), then through the lens once."""
        R, E, h, D = self.readout_s, self.exposure_s, self.view.h, self.view.D
        taus = np.linspace(-(R + E) / 2, (R + E) / 2, ROLLING_SAMPLES)
        cams = [(D[:, :3] @ Rt, D[:, :3] @ p + D[:, 3]) for p, Rt in map(pose_at, taus)]
        frames = [self.renderer.render(*c) for c in cams]
        boxes = [self.renderer.footprint(self.renderer.image_homography(*c)) for c in cams]
        boxes = [b for b in boxes if b is not None]
        out = frames[0].copy()
        if boxes:
            x0, y0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
            x1, y1 = max(b[2] for b in boxes), max(b[3] for b in boxes)
            box = self._sensor_rows()[y0:y1, x0:x1]
            rows = box.ravel()
            # the weights on a grid of ROW_STEP px over the rows, read at each pixel's row
            lo = np.floor(rows.min())
            grid = lo + ROW_STEP * np.arange(int((rows.max() - lo) / ROW_STEP) + 2)
            table = rolling_weights(row_time(grid, h, R), E, taus)
            W = table[np.rint((rows - lo) / ROW_STEP).astype(int)]  # (pixels, samples)
            stack = np.array([f[y0:y1, x0:x1].ravel() for f in frames], np.float64)
            blend = np.einsum("ij,ji->i", W, stack) + 0.5
            out[y0:y1, x0:x1] = blend.astype(np.uint8).reshape(box.shape)
        return self._lens(out)

    def _sensor_rows(self) -> np.ndarray:
        """(h, w): the sensor row each pixel of the pinhole image lands on through the lens."""
        if self._rows is None:
            v = self.view
            grid = np.stack(np.meshgrid(np.arange(v.w), np.arange(v.h)), -1).reshape(-1, 2)
            rows = distort(v.K, v.dist, grid.astype(float))[:, 1] if v.lens else grid[:, 1]
            self._rows = np.asarray(rows, float).reshape(v.h, v.w)
        return self._rows


def rolling_weights(t_rows: np.ndarray, exposure_s: float, taus: np.ndarray) -> np.ndarray:
    """(rows, samples) weights: row v's mean over its exposure window of the samples' linear
    interpolation in time (the hat function of each τ_j), rows sum to 1."""
    offsets = np.linspace(-0.5, 0.5, WINDOW_POINTS) * exposure_s if exposure_s else np.zeros(1)
    s = np.clip(t_rows[:, None] + offsets[None, :], taus[0], taus[-1])  # (rows, points)
    step = taus[1] - taus[0]
    hat = np.clip(1.0 - np.abs(s[:, :, None] - taus[None, None, :]) / step, 0.0, None)
    return hat.mean(axis=1)


def exposed(frames: list[np.ndarray]) -> np.ndarray:
    """A frame exposed while the scene moved: the mean of the instants' frames (uint8)."""
    return (np.mean(np.asarray(frames, np.float32), axis=0) + 0.5).astype(np.uint8)


def build(
    s: SensorConfig,
    supersample: int,
    background: int,
    tag_size_m: float,
    view: PinholeView,
    rng,
    readout_s: float = 0.0,
    detector: str = "clhbvs",
) -> RenderedCamera:
    """The camera over ``view`` with the sensor ``s``, ``supersample`` samples per pixel side,
    a scene of grey level ``background`` behind the tag of side ``tag_size_m``, and
    ``detector`` (clhbvs or visp) finding the tag's corners."""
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
    readout = (readout_s, s.exposure_s)
    found = _detector(detector, tag_size_m, view.K)
    return RenderedCamera(view, renderer, found, sensor, rng, maps, readout)


def _detector(name: str, tag_size_m: float, K: np.ndarray):
    """Our detector, or ViSP's in a clhbvs-visp process of its own (it ends with its stdin,
    when this process does). Only its corners leave the camera."""
    if name == "clhbvs":
        from clhbvs.vision.detect import TagDetector

        return TagDetector()
    from clhbvs.options import ConfigError
    from clhbvs.visp import INSTALL, Visp, VispMissing
    from clhbvs.visp.detect import VispTagDetector

    try:
        return VispTagDetector(Visp(), tag_size_m, K)
    except VispMissing:
        raise ConfigError(f"camera.detector: visp: {INSTALL}") from None
