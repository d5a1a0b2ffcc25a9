"""The Panda's kinematics from its URDF, in numpy: forward kinematics, Q_e's Jacobians and the
joint limits, for the checks made before a run (reachability, the tag in view at the start)
without loading pybullet. It has the interface robot.solve_ik drives; the loop itself computes
its kinematics with pybullet (robot.py), which this model matches to ≈ 1e-15 m (tested)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np

from clhbvs.frames import rpy_to_matrix, skew
from clhbvs.kinematics import Kinematics

URDF = "franka_panda/panda.urdf"
BASE, HAND = "panda_link0", "panda_hand"


@lru_cache(maxsize=1)
def _chain() -> tuple[tuple[np.ndarray, np.ndarray | None, float, float], ...]:
    """(T_parent_joint (4, 4), revolute axis in the joint frame or None if fixed, lower, upper)
    of each joint from the base to the hand, read from pybullet_data's URDF."""
    import pybullet_data  # the data files only: no pybullet

    root = ET.parse(Path(pybullet_data.getDataPath()) / URDF).getroot()

    def attr(j: ET.Element, tag: str, name: str, default: str = "") -> str:
        e = j.find(tag)
        return default if e is None else e.get(name, default)

    by_child = {attr(j, "child", "link"): j for j in root.iter("joint")}
    out, link = [], HAND
    while link != BASE:
        j = by_child[link]
        T = np.eye(4)
        T[:3, 3] = [float(v) for v in attr(j, "origin", "xyz", "0 0 0").split()]
        rpy = (float(v) for v in attr(j, "origin", "rpy", "0 0 0").split())
        T[:3, :3] = rpy_to_matrix(*rpy)
        axis, lo, hi = None, 0.0, 0.0
        if j.get("type") == "revolute":
            axis = np.array([float(v) for v in attr(j, "axis", "xyz").split()])
            lo, hi = float(attr(j, "limit", "lower")), float(attr(j, "limit", "upper"))
        out.append((T, axis, lo, hi))
        link = attr(j, "parent", "link")
    return tuple(reversed(out))


def _moved(T: np.ndarray, d: np.ndarray) -> np.ndarray:
    T = T.copy()
    T[:3, 3] = T[:3, 3] + d
    return T


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    K = skew(axis)
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


_I3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def _dot(a: Sequence[float], b: Sequence[float]) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _mul(A: list[list[float]], B: list[list[float]]) -> list[list[float]]:
    """A B of 3 × 3 matrices as nested lists."""
    cols = list(zip(*B))
    return [[_dot(row, col) for col in cols] for row in A]


def _rodrigues(axis: list[float], angle: float) -> list[list[float]]:
    """The rotation by ``angle`` about the unit ``axis`` (as _rotation), as nested lists."""
    x, y, z = axis
    s, c = math.sin(angle), math.cos(angle)
    v = 1.0 - c
    return [
        [c + x * x * v, x * y * v - z * s, x * z * v + y * s],
        [x * y * v + z * s, c + y * y * v, y * z * v - x * s],
        [x * z * v - y * s, y * z * v + x * s, c + z * z * v],
    ]


class PandaKinematics:
    """The arm's kinematic model (what solve_ik and the set-up checks need of a robot)."""

    def __init__(self, T_hand_tag: np.ndarray, link_errors: np.ndarray | None = None):
        """``link_errors`` (9, 3): the arm as built, each joint origin from the base to the hand
        moved in its parent link's frame (urdf.panda_urdf's); None: the nominal arm."""
        self.T_hand_tag = np.asarray(T_hand_tag, float)
        self.chain = _chain()
        if link_errors is not None:
            d = np.asarray(link_errors, float).reshape(len(self.chain), 3)
            self.chain = tuple(
                (_moved(T, e), axis, lo, hi) for (T, axis, lo, hi), e in zip(self.chain, d)
            )
        self._float_chain = [(T[:3, :3].tolist(), T[:3, 3].tolist()) for T, _, _, _ in self.chain]
        self._axes = [None if a is None else a.tolist() for _, a, _, _ in self.chain]
        joints = [j for j in self.chain if j[1] is not None]
        self.q_lower = np.array([j[2] for j in joints])
        self.q_upper = np.array([j[3] for j in joints])
        self.q = np.zeros(7)

    def reset(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, float)[:7].copy()

    def _frames(self, q: np.ndarray) -> tuple[np.ndarray, list[list[float]], list[list[float]]]:
        """T_base_tag, and the origin and the axis in {B} of each revolute joint at q, in Python
        floats (a 4 × 4 NumPy product a joint costs more than its arithmetic)."""
        R, o, origins, axes, i = _I3, [0.0, 0.0, 0.0], [], [], 0
        for (Rj, tj), axis in zip(self._float_chain, self._axes):
            o = [o[r] + _dot(R[r], tj) for r in range(3)]  # T ← T T_joint
            R = _mul(R, Rj)
            if axis is not None:
                origins.append(o)
                axes.append([_dot(row, axis) for row in R])
                R = _mul(R, _rodrigues(axis, float(q[i])))
                i += 1
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, o
        return T @ self.T_hand_tag, origins, axes

    def tag_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position of Q_e, R_base_tag) in {B} at the configuration set by ``reset``."""
        T = self._frames(self.q)[0]
        return T[:3, 3], T[:3, :3]

    def batch(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``kinematics`` at n configurations q (n, ≥ 7) at once: Q_e's position (n, 3),
        R_base_tag (n, 3, 3), J_v (n, 3, 7) and J_w (n, 3, 7)."""
        return self.batch_all(q)[:4]

    def parent_rotations(self, q: np.ndarray) -> np.ndarray:
        """(n, 9, 3, 3) each joint origin's parent link orientation in {B} at q (n, ≥ 7): a
        link error d_i moves every point after it by R_i d_i."""
        return self.batch_all(q)[4]

    def batch_all(self, q: np.ndarray):
        """``batch``'s four and ``parent_rotations``, from one pass down the chain."""
        q = np.asarray(q, float)[:, :7]
        T = np.broadcast_to(np.eye(4), (len(q), 4, 4)).copy()
        origins, axes, parents, i = [], [], [], 0
        for T_joint, axis, _, _ in self.chain:
            parents.append(T[:, :3, :3].copy())
            T = T @ T_joint
            if axis is not None:
                origins.append(T[:, :3, 3].copy())
                axes.append(T[:, :3, :3] @ axis)
                K = skew(axis)
                s, c = np.sin(q[:, i])[:, None, None], np.cos(q[:, i])[:, None, None]
                T[:, :3, :3] = T[:, :3, :3] @ (np.eye(3) + s * K + (1.0 - c) * (K @ K))
                i += 1
        T = T @ self.T_hand_tag
        p, O, Z = T[:, :3, 3], np.stack(origins, axis=1), np.stack(axes, axis=1)
        J_v = np.cross(Z, p[:, None, :] - O).transpose(0, 2, 1)
        return p, T[:, :3, :3], J_v, Z.transpose(0, 2, 1), np.stack(parents, axis=1)

    def kinematics(self, q9: np.ndarray) -> Kinematics:
        T, origins, axes = self._frames(np.asarray(q9, float))
        p, Z = T[:3, 3], np.array(axes)
        J_w = Z.T
        J_v = np.zeros((4, 7))
        J_v[:3] = np.cross(Z, p - np.array(origins)).T  # one call: per-row identical, 20× faster
        return Kinematics(np.append(p, 1.0), J_v, J_w, T[:3, :3])
