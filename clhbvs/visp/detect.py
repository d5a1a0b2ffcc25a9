"""ViSP's AprilTag detector (vpDetectorAprilTag, 36h11) with ours' interface: Q_1..Q_4 in our
pixel convention.

Two conventions checked against the renderer's truth (tests/test_visp.py), not assumed:
- corner order: ViSP's corners 0..3 of our tag are Q_3, Q_4, Q_1, Q_2;
- pixel origin: ViSP (the AprilTag library) puts a pixel's centre at +0.5 of ours (OpenCV's,
  the renderer's: pixel (u, v) is centred on integer u, v); over 200 rendered frames its raw
  corners sit at +0.50 px in u and in v, so ORIGIN_PX is taken off.
"""

from __future__ import annotations

import numpy as np

from clhbvs.vision.tag import MARKER_ID

TO_Q = [2, 3, 0, 1]  # ViSP's corner k of the tag → our Q_(k+1) order
ORIGIN_PX = 0.5  # ViSP's pixel coordinates minus ours


class VispTagDetector:
    """detect(img) → Q_1..Q_4 (4, 2) or None, as vision.detect.TagDetector; one ViSP process."""

    origin_px = ORIGIN_PX

    def __init__(self, visp, size_m: float = 0.1, K: np.ndarray | None = None):
        self.visp, self.size_m = visp, size_m
        self.K = np.eye(3) if K is None else np.asarray(K, float)

    def reset(self) -> None:
        """ViSP searches every frame whole: nothing to forget."""

    def find(self, img: np.ndarray, size_m: float, K: np.ndarray):
        """(Q_1..Q_4 in our pixels, ViSP's T_cam_tag of its centred tag frame) or None; ViSP
        is given K in its own pixel convention (the principal point + ORIGIN_PX)."""
        K_visp = np.array(K, float)
        K_visp[:2, 2] += ORIGIN_PX
        for tag_id, corners, T in self.visp.apriltag(img, size_m, K_visp):
            if tag_id == MARKER_ID:
                return corners[TO_Q] - ORIGIN_PX, T
        return None

    def detect(self, img: np.ndarray) -> np.ndarray | None:
        found = self.find(img, self.size_m, self.K)
        return None if found is None else found[0]
