"""Feature detection with OpenCV's ArUco module (AprilTag 36h11), subpixel corner refinement.

Searches a window around the last detection first (as tracking detectors do), the whole frame
when that fails.
"""

from __future__ import annotations

import cv2
import numpy as np

from clhbvs.vision.tag import DICTIONARY, MARKER_ID, corners_to_features


def refine_corners(
    img: np.ndarray, Q: np.ndarray, half_width_px: float = 3.0, n_samples: int = 24
) -> np.ndarray:
    """Corners as intersections of the marker's four outer edges, each edge a line fitted to
    subpixel edge points. An edge point is found on a profile across the edge by the area
    method: the distance from the dark end to the edge is ∫ (I_bright − I)/(I_bright − I_dark),
    exact for any symmetric blur of a straight step edge.  Q: (4, 2) ordered around the marker.
    """
    img = img.astype(np.float32)
    centre = Q.mean(axis=0)
    offsets = np.arange(-half_width_px, half_width_px + 1e-9, 0.25)
    lines = []
    for i in range(4):
        a, b = Q[i], Q[(i + 1) % 4]
        d = (b - a) / np.linalg.norm(b - a)
        n = np.array([d[1], -d[0]])
        if n @ (a - centre) < 0:
            n = -n  # outward: from the black border to the white quiet zone
        s = np.linspace(0.12, 0.88, n_samples)
        base = a + s[:, None] * (b - a)  # (S, 2)
        pts = base[:, None, :] + offsets[None, :, None] * n  # (S, O, 2)
        prof = cv2.remap(
            img,
            pts[..., 0].astype(np.float32),
            pts[..., 1].astype(np.float32),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )  # (S, O)
        dark, bright = np.median(prof[:, :3]), np.median(prof[:, -3:])
        if bright - dark < 10.0:
            return Q  # no usable contrast: keep the detector's corners
        frac = np.clip((bright - prof) / (bright - dark), 0.0, 1.0)
        step = offsets[1] - offsets[0]
        dist = step * (frac.sum(axis=1) - 0.5 * (frac[:, 0] + frac[:, -1]))  # trapezoid rule
        edge = base + (offsets[0] + dist)[:, None] * n
        c = edge.mean(axis=0)
        _, _, Vt = np.linalg.svd(edge - c)
        normal = Vt[1]
        lines.append(np.append(normal, -normal @ c))  # l·[x, y, 1] = 0
    out = np.empty_like(Q)
    for i in range(4):  # corner i lies on edges (i−1 → i) and (i → i+1)
        p = np.cross(lines[i - 1], lines[i])
        if abs(p[2]) < 1e-12:
            return Q
        out[i] = p[:2] / p[2]
    return out


class TagDetector:
    def __init__(self, roi_margin_px: int = 40):
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 4
        params.cornerRefinementMaxIterations = 50
        params.cornerRefinementMinAccuracy = 0.001
        self._det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(DICTIONARY), params)
        self.roi_margin = roi_margin_px
        self._last: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the last detection: the next frame is searched whole (a new, unrelated view)."""
        self._last = None

    def _detect(self, img: np.ndarray, x0: int = 0, y0: int = 0) -> np.ndarray | None:
        corners, ids, _ = self._det.detectMarkers(img)
        if ids is None:
            return None
        for c, i in zip(corners, ids.reshape(-1)):
            if i == MARKER_ID:
                Q = corners_to_features(c)
                return refine_corners(img, Q) + np.array([x0, y0])
        return None

    def detect(self, img: np.ndarray) -> np.ndarray | None:
        """Q_1..Q_4 pixels (4, 2), or None if the tag is not found."""
        if self._last is not None:
            h, w = img.shape
            lo = np.maximum(np.floor(self._last.min(axis=0)) - self.roi_margin, 0).astype(int)
            hi = np.minimum(np.ceil(self._last.max(axis=0)) + self.roi_margin, [w, h]).astype(int)
            found = self._detect(img[lo[1] : hi[1], lo[0] : hi[0]], lo[0], lo[1])
            if found is not None:
                self._last = found
                return found
        self._last = self._detect(img)
        return self._last
