"""The typed records a run produces; sinks receive them through ``Sink.write``.

A control tick writes, in this order: ``Transforms``, maybe an ``Image``, any ``Event``s, the
``TickRecord``, its ``GroundTruth``, then ``Sink.end_tick``. The fields of ``TickRecord`` and
``GroundTruth`` are those of recording/schema.py (a test keeps them equal); vectors are lists
of floats, as protobuf takes them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


@dataclass
class TickRecord:
    """What the controller and the estimator saw and did at one control tick."""

    t: float
    q: list[float]
    qd: list[float]
    qd_c: list[float]
    tau: list[float]
    p: list[float]
    p_d: list[float]
    e_v: list[float]
    e_w: list[float]
    vartheta: list[float]
    vartheta_d: list[float]
    alpha: float
    alpha_d: float
    z_hat: float
    z_d: float
    theta_hat: list[float]
    d34_hat: float
    xi: list[float]
    psi_min_eig: float
    window_frozen: float
    eps_p: list[float]
    eps_p_ref: list[float]
    jp_cond: float
    target_visible: float
    t_exposure: float


@dataclass
class GroundTruth:
    """What only the simulator knows at the same tick."""

    t: float
    theta: list[float]
    d34: float
    z: float
    p_true: list[float]
    x_base: list[float]
    x_d_base: list[float]
    vartheta_true: list[float]
    corners_base: list[float]


@dataclass
class Event:
    """Something that happened (kinds: schema.EVENT_KINDS)."""

    t: float
    event: str
    detail: str = ""


class FrameTransform(NamedTuple):
    parent: str
    child: str
    translation: np.ndarray | Sequence[float]  # (3,)
    quat_xyzw: np.ndarray | Sequence[float]  # (4,)


@dataclass
class Transforms:
    t: float
    frames: list[FrameTransform]


@dataclass
class Image:
    t: float
    data: bytes  # encoded
    fmt: str  # jpeg | png


@dataclass
class CameraInfo:
    t: float
    K: np.ndarray
    width: int
    height: int


Record = TickRecord | GroundTruth | Event | Transforms | Image | CameraInfo
