"""The arm as configured: its start, the tag on its hand, how commands reach its joints (one
registry of command interfaces) and what the controller reads of its joints."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Literal

from pydantic import Field

from clhbvs.franka import FrankaInterfaceConfig, VelocityStream
from clhbvs.options import FiniteFloat, HandFloat, NonNegFloat, Options, PosFloat


class TagConfig(Options):
    """The square tag plate on the hand (its four corners are the feature points)."""

    size_m: Annotated[float, Field(strict=True, gt=0, le=1.0, allow_inf_nan=False)] = Field(
        0.2, description="side of the square between the four feature points (m)"
    )
    center_in_hand_m: Annotated[list[HandFloat], Field(min_length=3, max_length=3)] = Field(
        [0.07, 0.0, 0.06], description="plate centre in the hand frame (m)"
    )
    size_error_std_m: NonNegFloat = Field(
        0.0,
        description="the tag as made: its true side differs from size_m by a draw of this std "
        "per run (m); the lab knows size_m",
    )
    mount_error_std_m: NonNegFloat = Field(
        0.0,
        description="the tag as mounted: its centre off center_in_hand_m by a draw of this std "
        "per axis, per run (m)",
    )
    mount_error_std_deg: NonNegFloat = Field(
        0.0,
        description="the tag as mounted: turned about its centre by a rotation vector drawn with "
        "this std per axis, per run (°)",
    )


@dataclass(frozen=True)
class Interface:
    """A way commands reach the joints: ``stream(robot_cfg, physics_dt)`` is the per-physics-
    step command stream between the held q̇_c and the joint velocity loop (None: q̇_c itself)."""

    stream: Callable[[RobotConfig, float], VelocityStream | None]
    label: str


def _libfranka(r: RobotConfig, dt: float) -> VelocityStream:
    return VelocityStream(dt, r.libfranka.cutoff_hz, r.libfranka.rate_limit)


# robot.interface → how commands reach the joints; the config's literal reads this table
INTERFACES: dict[str, Interface] = {
    "ideal": Interface(lambda r, dt: None, "q̇_c held between control ticks"),
    "libfranka": Interface(_libfranka, "libfranka's 1-kHz stream (low-pass, limitRate)"),
}


class RobotConfig(Options):
    """The Panda: start, tag mounting, command interface, joint readings."""

    q0: Annotated[list[FiniteFloat], Field(min_length=7, max_length=7)] = Field(
        description="start configuration, 7 joint angles (rad)"
    )
    velocity_gain: PosFloat = Field(
        150.0, description="k_v of the computed-torque joint-velocity loop (1/s)"
    )
    tag: TagConfig = Field(TagConfig(), description="the tag plate and where it sits on the hand")
    interface: Literal[tuple(INTERFACES)] = Field(  # type: ignore[valid-type]
        "ideal", description="ideal: q̇_c held between ticks; libfranka: the Panda's 1-kHz stream"
    )
    libfranka: FrankaInterfaceConfig = Field(
        FrankaInterfaceConfig(), description="libfranka interface: low-pass and rate limiting"
    )
    joint_noise_std_rad: NonNegFloat = Field(
        0.0, description="white noise on the controller's joint reading, per tick (rad)"
    )
    joint_offset_std_rad: NonNegFloat = Field(
        0.0,
        description="the arm as built: fixed joint zero offsets of the reading, drawn per run "
        "(rad); a kinematic calibration error",
    )
    joint_velocity: Literal["simulator", "differenced"] = Field(
        "simulator",
        description="the q̇ the controller reads: the simulator's; differenced: (q_read(t) − "
        "q_read(t − T)) / T over the control period T = 1 / camera.fps, what a controller "
        "computes from its readings (it lags by T / 2 and carries √2 σ_q / T of noise)",
    )
    link_error_std_m: NonNegFloat = Field(
        0.0,
        description="the arm as built: every joint origin from the base to the hand off its "
        "URDF position by a draw of this std per axis, per run (m); the controller's model is "
        "the URDF",
    )
