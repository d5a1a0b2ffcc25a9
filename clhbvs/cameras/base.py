"""What every camera model shares: the observation the controller gets, the ground truth the
log gets, the view of the tag through the true camera, and the checks of visibility.

``observe`` returns a ``Shot``: the ``Observation`` (the four feature pixels Q_1..Q_4 of the raw
image, or None when the target is lost — out of view, facing away, not detected, dropped frame;
never NaN — and the frame itself for a model that forms images) and the noise-free truth, which
only the log reads.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from clhbvs.camera import distort, project
from clhbvs.observation import Observation


@dataclass(frozen=True)
class Shot:
    """One frame: the observation and the simulator's truth of it."""

    observation: Observation
    pixels_true: np.ndarray  # (4, 2) noise-free raw-image pixels
    depths_true: np.ndarray  # (4,)


# the tag's true pose dt seconds after the image's timestamp (dt ≤ the latency): (p, R_base_tag)
PoseAt = Callable[[float], tuple[np.ndarray, np.ndarray]]


class Camera(Protocol):
    @property
    def D(self) -> np.ndarray:
        """True extrinsics [R_cam_base, t_cam_base] (3, 4)."""
        ...

    def observe(
        self,
        p_base: np.ndarray,
        R_base_tag: np.ndarray,
        motion: list | None = None,
        pose_at: PoseAt | None = None,
    ) -> Shot:
        """The tag at (p_base, R_base_tag) at the image's timestamp; ``motion``: its poses over
        the exposure [(p, R), …] for a model that forms images (motion blur); ``pose_at``: its
        pose at any instant about the stamp, for a rolling shutter (None: it stood still)."""
        ...

    def set_extrinsics(self, D: np.ndarray) -> None:
        """Move the camera (the bump)."""
        ...

    def reset(self) -> None:
        """Forget what earlier frames taught it (the next frame is searched whole)."""
        ...


def in_image(pix: np.ndarray, z: np.ndarray, width: int, height: int, margin: float = 2.0) -> bool:
    return bool(
        np.all(z > 0)
        and np.all(pix >= margin)
        and np.all(pix[:, 0] <= width - 1 - margin)
        and np.all(pix[:, 1] <= height - 1 - margin)
    )


def faces_camera(D: np.ndarray, p_base: np.ndarray, R_base_tag: np.ndarray) -> bool:
    """The tag's front (its +z normal) is turned towards the camera, by more than ≈ 6°."""
    n_cam = D[:, :3] @ R_base_tag[:, 2]
    X = D[:, :3] @ p_base + D[:, 3]
    return bool(n_cam @ X < -0.1 * np.linalg.norm(X))


class PinholeView:
    """Where the tag's points fall in the true camera: the ground truth every model shares.
    K is the camera's own pinhole; ``dist`` its lens (Brown–Conrady, OpenCV's order), which
    distorts the raw image (all zero: none)."""

    def __init__(
        self,
        K: np.ndarray,
        D: np.ndarray,
        P_tag: np.ndarray,
        width: int,
        height: int,
        dist: Sequence[float] = (0.0,) * 5,
    ):
        self.K, self.D, self.P_tag, self.w, self.h = K, D, P_tag, width, height
        self.dist = tuple(float(d) for d in dist)
        self.lens = any(self.dist)
        self.K_inv = np.linalg.inv(K)

    def truth(self, p_base: np.ndarray, R_base_tag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free raw-image pixels (4, 2) and depths (4,) of the tag's points."""
        return self.image_of(p_base + self.P_tag @ R_base_tag.T)

    def image_of(self, P_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Raw-image pixels (N, 2) and depths (N,) of base-frame points P_base (N, 3)."""
        pix, z = project(self.K, self.D, P_base)
        return (distort(self.K, self.dist, pix, self.K_inv) if self.lens else pix), z


def row_time(v: np.ndarray, height: int, readout_s: float) -> np.ndarray:
    """When rows v (px, fractional) are exposed, from the image's timestamp (its middle row's)."""
    return (np.asarray(v, float) / (height - 1) - 0.5) * readout_s


def rolling_truth(
    view: PinholeView, p_base: np.ndarray, R_base_tag: np.ndarray, pose_at: PoseAt, readout_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Each point where the tag was when the row it falls on was exposed: the fixed point of
    v ↦ the point's row at the time of row v, from the stamp's pose (each pass shrinks the
    error by (row speed × readout / height), ≲ 1e-2 here: three passes leave < 1e-6 px)."""
    pix, z = view.truth(p_base, R_base_tag)
    P = np.empty((len(view.P_tag), 3))
    for _ in range(3):
        for i, dt in enumerate(row_time(pix[:, 1], view.h, readout_s)):
            p, R = pose_at(float(dt))
            P[i] = (p + view.P_tag @ R.T)[i]  # point i where it was at its row's time
        pix, z = view.image_of(P)
    return pix, z


class OnView:
    """A camera model over a PinholeView: the true extrinsics are the view's."""

    view: PinholeView

    @property
    def D(self) -> np.ndarray:
        return self.view.D

    def set_extrinsics(self, D: np.ndarray) -> None:
        self.view.D = D

    def reset(self) -> None:
        pass
