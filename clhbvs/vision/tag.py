"""The tag plate's texture: an AprilTag 36h11 whose four outer corners are Q_1..Q_4.

Tag frame (see frames.py): Q_1 = (0, 0) is the marker's bottom-left outer corner, x to the right,
y up, the marker spans [0, s]², a white quiet zone of ``margin`` surrounds it on the plate.
Texel (column c, row r) has its centre at X = X0 + (c + ½)τ, Y = Y1 − (r + ½)τ (rows go down).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

DICTIONARY = cv2.aruco.DICT_APRILTAG_36h11
MARKER_ID = 0
CELLS = 8  # 6×6 data bits + one black border cell on each side


@dataclass(frozen=True)
class TagTexture:
    image: np.ndarray  # (N, N) uint8
    A_plate_texel: np.ndarray  # (3, 3): [X, Y, 1] = A [c, r, 1] in the tag plane (m)
    size_m: float
    margin_m: float


def make_texture(
    size_m: float, margin_m: float | None = None, texels_per_cell: int = 64
) -> TagTexture:
    """A plate of side s + 2·margin with the marker in the middle (black = 0, white = 255)."""
    margin_m = 0.15 * size_m if margin_m is None else margin_m
    dictionary = cv2.aruco.getPredefinedDictionary(DICTIONARY)
    marker = cv2.aruco.generateImageMarker(dictionary, MARKER_ID, CELLS * texels_per_cell)
    tau = size_m / marker.shape[0]  # texel size (m)
    pad = int(round(margin_m / tau))
    image = cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
    margin_m = pad * tau
    x0, y1 = -margin_m, size_m + margin_m
    A = np.array([[tau, 0.0, x0 + 0.5 * tau], [0.0, -tau, y1 - 0.5 * tau], [0.0, 0.0, 1.0]])
    return TagTexture(image, A, size_m, margin_m)


def corners_to_features(corners: np.ndarray) -> np.ndarray:
    """ArUco corner order (TL, TR, BR, BL of the marker image) → Q_1..Q_4 (BL, BR, TR, TL)."""
    return np.asarray(corners, float).reshape(4, 2)[[3, 2, 1, 0]]
