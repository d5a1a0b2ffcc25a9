"""The simulator's truth: the camera as it is (its pose, intrinsics and lens), the arm as built
(its joint zero offsets) and the tag as mounted. Only the simulated plant, the logs and the
metrics read it; the controller side sees ``lab.Lab`` and observations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from clhbvs.urdf import panda_urdf


@dataclass(frozen=True)
class World:
    D: np.ndarray  # [R_cam_base, t_cam_base] of the true camera (3, 4)
    K: np.ndarray  # the camera's own intrinsics (3, 3)
    dist: tuple[float, ...]  # its lens, Brown–Conrady (k1, k2, p1, p2, k3)
    tag_size: float  # the tag's side (m)
    P_tag: np.ndarray  # (4, 3) the tag's points in its frame
    T_hand_tag: np.ndarray  # (4, 4) the tag as mounted on the hand
    joint_offsets: np.ndarray  # (7,) the arm as built: zero offsets of the joint readings
    link_errors: np.ndarray  # (9, 3) the arm as built: its joint origins' errors (m)

    @property
    def urdf(self) -> str:
        """The arm as built, the file pybullet loads for it."""
        return panda_urdf(self.link_errors)
