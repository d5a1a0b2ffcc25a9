"""The Panda's kinematics from its URDF, in numpy: forward kinematics, Q_e's Jacobians and the
joint limits, for the checks made before a run (reachability, the tag in view at the start)
without loading pybullet. It has the interface robot.solve_ik drives; the loop itself computes
its kinematics with pybullet (robot.py), which this model matches to ≈ 1e-15 m (tested)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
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
        joints = [j for j in self.chain if j[1] is not None]
        self.q_lower = np.array([j[2] for j in joints])
        self.q_upper = np.array([j[3] for j in joints])
        self.q = np.zeros(7)

    def reset(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, float)[:7].copy()

    def _frames(self, q: np.ndarray) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
        """T_base_tag and (origin, axis in {B}) of each revolute joint at q."""
        T, axes, i = np.eye(4), [], 0
        for T_joint, axis, _, _ in self.chain:
            T = T @ T_joint
            if axis is not None:
                axes.append((T[:3, 3].copy(), T[:3, :3] @ axis))
                R = np.eye(4)
                R[:3, :3] = _rotation(axis, float(q[i]))
                T = T @ R
                i += 1
        return T @ self.T_hand_tag, axes

    def tag_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position of Q_e, R_base_tag) in {B} at the configuration set by ``reset``."""
        T, _ = self._frames(self.q)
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
        T, axes = self._frames(np.asarray(q9, float))
        p = T[:3, 3]
        origins, Z = (np.array(a) for a in zip(*axes, strict=True))
        J_w = Z.T
        J_v = np.zeros((4, 7))
        J_v[:3] = np.cross(Z, p - origins).T  # one call: per-row identical, 20× faster
        return Kinematics(np.append(p, 1.0), J_v, J_w, T[:3, :3])
