"""The experiment configuration: the sections, each defined beside the code it configures,
composed into one frozen model. Loading, ``extends:`` and ``--set`` overrides: config_io.py.

Every float is finite; unknown keys are errors. ``ConfigError`` carries messages that name the
field path (``estimator.theta0``) or the file.
"""

from __future__ import annotations

from typing import Annotated, Any

import yaml
from pydantic import Field, field_validator, model_validator

from clhbvs.arm import RobotConfig
from clhbvs.cameras import CameraConfig
from clhbvs.control import ControllerConfig
from clhbvs.estimators import DEFAULT_KIND, EstimatorConfig
from clhbvs.estimators.base import DUMP_ORDER
from clhbvs.lab import CalibrationConfig
from clhbvs.options import ConfigError, Options, PosFloat
from clhbvs.supervision import TargetLostConfig
from clhbvs.trajectory import TrajectoryConfig

__all__ = ["ConfigError", "ExperimentConfig", "config_to_yaml"]

MAX_STEPS_PER_TICK = 10_000  # physics steps of one control period (the paper's: 33)
MAX_TICKS = 1_000_000  # control ticks of one run (9.3 h at 30 fps; a tick's reference is kept)


class ExperimentConfig(Options):
    """One experiment: the world simulated, what the lab knows of it, the controller, the
    estimator and the desired motion."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$", min_length=1, max_length=64)] = Field(
        description="run name: the run directory's prefix (letters, digits, _ . -)"
    )
    seed: Annotated[int, Field(strict=True, ge=0)] = Field(
        0, description="seed of every random effect of the run (pixel noise, sensor, drops, joints)"
    )
    duration_s: PosFloat = Field(description="simulated time (s)")
    physics_hz: PosFloat = Field(
        990.0, description="physics rate (Hz); a whole multiple of camera.fps (990 = 33 × 30)"
    )
    camera: CameraConfig = Field(
        description="the camera: intrinsics, true placement, image model and its effects"
    )
    calibration: CalibrationConfig = Field(
        CalibrationConfig(), description="where the controller's calibrated D̂_r and K̂ come from"
    )
    robot: RobotConfig = Field(
        description="the Panda: start, tag mounting, command interface, joint readings"
    )
    controller: ControllerConfig = Field(
        ControllerConfig(), description="gains of the HBVS law (24)–(25)"
    )
    target_lost: TargetLostConfig = Field(
        TargetLostConfig(), description="what the robot does while the tag is not seen"
    )
    estimator: EstimatorConfig = Field(
        description="the parameter update law and its options: kind composite (the paper's "
        "(34)), gradient (without the composite term), fixed (θ̂ held at θ̂_r, the ViSP-style "
        "baseline) or ml ((34) fed by the maximum-likelihood pose); each kind has its own options"
    )
    trajectory: TrajectoryConfig = Field(
        description="the desired motion of Q_e and the tag, and the reference plane ℵ_r"
    )

    @field_validator("estimator", mode="before")
    @classmethod
    def _default_kind(cls, v: Any) -> Any:
        if isinstance(v, dict) and "kind" not in v:
            return {"kind": DEFAULT_KIND, **v}
        return v

    @model_validator(mode="after")
    def _rates(self) -> ExperimentConfig:
        ratio = self.physics_hz / self.camera.fps
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"physics_hz ({self.physics_hz:g}) must be a whole multiple of camera.fps "
                f"({self.camera.fps:g}) so that the controller runs on physics steps"
            )
        if round(ratio) > MAX_STEPS_PER_TICK:
            raise ValueError(
                f"physics_hz: {round(ratio)} physics steps per camera frame (physics_hz / "
                f"camera.fps) is more than {MAX_STEPS_PER_TICK} (the paper's: 33)"
            )
        c = self.camera
        lead = max(c.clock_offset_s, c.clock_offset_s + 1e-6 * c.clock_drift_ppm * self.duration_s)
        if lead > c.latency_s + 1e-12:
            raise ValueError(
                f"camera.clock_offset_s: an image stamped {lead:g} s late (clock_offset_s + "
                f"clock_drift_ppm × 1e-6 × duration_s) would be paired with a joint state after "
                f"the tick's: set camera.latency_s ≥ {lead:g}"
            )
        ticks, fps = self.duration_s * self.camera.fps, self.camera.fps
        if ticks > MAX_TICKS:
            raise ValueError(
                f"duration_s: {self.duration_s:g} s at {fps:g} fps is {ticks:.3g} control "
                f"ticks, more than {MAX_TICKS:,} (≈ {MAX_TICKS / fps / 3600:.1f} h)"
            )
        return self

    @property
    def substeps(self) -> int:
        return int(round(self.physics_hz / self.camera.fps))


def config_to_yaml(cfg: ExperimentConfig) -> str:
    """The fully resolved config as YAML (what a run directory keeps); the estimator's
    options in DUMP_ORDER, a kind's own after them."""
    data = cfg.model_dump(mode="json")
    est = data["estimator"]
    rank = {k: i for i, k in enumerate(DUMP_ORDER)}
    data["estimator"] = dict(sorted(est.items(), key=lambda kv: rank.get(kv[0], len(rank))))
    return yaml.safe_dump(data, sort_keys=False)
