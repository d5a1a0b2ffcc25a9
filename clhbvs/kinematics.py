"""The arm's kinematics as the controller uses them: Q_e's position and Jacobians (21), and the
model that computes them from a joint reading (robot.ArmModel: the nominal arm in a pybullet
client of its own)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class Kinematics:
    """What the controller may know from the robot model, for Q_e (the tag-frame origin)."""

    bx: np.ndarray  # homogeneous position of Q_e in {B} (4,)
    J_v: np.ndarray  # (4, 7) homogeneous translational Jacobian (last row 0)
    J_w: np.ndarray  # (3, 7) rotational Jacobian
    R_base_tag: np.ndarray  # (3, 3)

    def corners(self, P_tag: np.ndarray) -> np.ndarray:
        """The tag's points P_tag (N, 3, in the tag frame, Q_e at 0) in {B}: (N, 3)."""
        return self.bx[:3] + P_tag @ self.R_base_tag.T


@dataclass(frozen=True)
class TagPose:
    """Q_e's pose in {B} without the Jacobians: what the simulator's truth needs of the tag."""

    p: np.ndarray  # position of Q_e in {B} (3,)
    R_base_tag: np.ndarray  # (3, 3)


class KinematicModel(Protocol):
    """A model of the arm: kinematics at a configuration, and its joint limits."""

    q_lower: np.ndarray  # (7,)
    q_upper: np.ndarray

    def kinematics(self, q9: np.ndarray) -> Kinematics: ...

    def limit_command(self, q: np.ndarray, qdot_c: np.ndarray) -> np.ndarray: ...

    def centering(self, q: np.ndarray, speed: float) -> np.ndarray: ...

    def at_limit(self, q: np.ndarray) -> str: ...

    def close(self) -> None: ...
