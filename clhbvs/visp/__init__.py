"""ViSP 3.5 beside ours (optional): its pose (vpPose), its hand-eye calibration
(vpHandEyeCalibration) and its AprilTag detector (vpDetectorAprilTag), through ``clhbvs-visp``,
a small C++ program built against Debian's libvisp packages by ``make visp`` (helper.cpp beside
this file). Nothing else in clhbvs needs it; asking for it without it says how to install it.

A separate process rather than a Python extension: ViSP 3.5 has no Python bindings, the helper
needs no Python headers or build system, and a crash inside ViSP cannot take a run down with it.
It reads requests on stdin and answers a line each; it ends when its stdin closes, so it never
outlives the process that started it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

HELPER = "clhbvs-visp"
INSTALL = (
    "the ViSP backend is not installed: `make visp` installs Debian's libvisp 3.5 packages "
    f"and builds {HELPER} (or set CLHBVS_VISP to a built {HELPER})"
)


class VispMissing(RuntimeError):
    """clhbvs-visp is not there (the message says how to install it)."""


class VispError(RuntimeError):
    """ViSP answered a request with a failure (the message is ViSP's)."""


def helper_path() -> Path | None:
    """$CLHBVS_VISP, else clhbvs-visp beside the running Python (where `make visp` puts it),
    else on PATH; None when none is an executable file."""
    named = os.environ.get("CLHBVS_VISP")
    if named:
        p = Path(named)
        return p if p.is_file() and os.access(p, os.X_OK) else None
    beside = Path(sys.executable).parent / HELPER
    if beside.is_file() and os.access(beside, os.X_OK):
        return beside
    found = shutil.which(HELPER)
    return Path(found) if found else None


def available() -> bool:
    return helper_path() is not None


def _numbers(values) -> str:
    return " ".join(repr(float(v)) for v in np.asarray(values, float).reshape(-1))


def _matrix(values: list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :] = np.asarray(values, float).reshape(3, 4)
    return T


class Visp:
    """One clhbvs-visp process (a context manager; ``close`` ends it)."""

    def __init__(self) -> None:
        path = helper_path()
        if path is None:
            raise VispMissing(INSTALL)
        import tempfile

        self._err = tempfile.TemporaryFile()  # a file, not a pipe: it never fills and blocks
        self._proc = subprocess.Popen(
            [str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._err
        )
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._in, self._out = self._proc.stdin, self._proc.stdout

    def __enter__(self) -> Visp:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._proc.poll() is None:
            self._in.close()
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._out.close()
        self._err.close()

    def _ask(self, request: str, payload: bytes = b"") -> list[str]:
        try:
            self._in.write(request.encode("ascii") + b"\n" + payload)
            self._in.flush()
        except BrokenPipeError:
            pass  # it ended: the reply below is empty
        reply = self._out.readline().decode("ascii", "replace").split()
        if not reply:
            self._proc.wait(timeout=5)
            self._err.seek(0)
            err = self._err.read()[-2000:].decode("utf-8", "replace").strip()
            raise VispError(f"{HELPER} ended without an answer: {err or 'no message'}")
        if reply[0] != "ok":
            raise VispError(" ".join(reply[1:]))
        return reply[1:]

    def version(self) -> str:
        return self._ask("version")[0]

    def pose(
        self, K: np.ndarray, points: np.ndarray, pixels: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """T_cam_obj (4×4) of the object ``points`` (n, 3) seen at the undistorted ``pixels``
        (n, 2) = (u, v) through a pinhole ``K``, and ViSP's residual (Σ squared normalised
        image errors): ViSP's Dementhon and Lagrange starts, each refined by virtual visual
        servoing, the lower residual kept."""
        rows = np.hstack([np.asarray(points, float), np.asarray(pixels, float)])
        head = _numbers([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
        out = self._ask(f"pose {head} {len(rows)} {_numbers(rows)}")
        return _matrix([float(v) for v in out[:12]]), float(out[12])

    def hand_eye(self, cMo: list[np.ndarray], rMe: list[np.ndarray]) -> np.ndarray:
        """ViSP's eye-in-hand eMc from cMo_i and rMe_i (4×4 each) with rMe_i · eMc · cMo_i
        constant: its closed-form rotation and translation, then its virtual visual servoing."""
        body = " ".join(f"{_numbers(a[:3])} {_numbers(b[:3])}" for a, b in zip(cMo, rMe))
        return _matrix([float(v) for v in self._ask(f"handeye {len(cMo)} {body}")])

    def apriltag(
        self, image: np.ndarray, size_m: float, K: np.ndarray
    ) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """The 36h11 tags in an 8-bit grey ``image``: (id, corners (4, 2) as (u, v) in ViSP's
        order, T_cam_tag of ViSP's tag frame — centred — from its default pose method)."""
        img = np.ascontiguousarray(image, dtype=np.uint8)
        h, w = img.shape
        head = f"apriltag {w} {h} {_numbers([size_m, K[0, 0], K[1, 1], K[0, 2], K[1, 2]])}"
        out = self._ask(head, img.tobytes())
        tags, k = [], 1
        for _ in range(int(out[0])):
            vals = [float(v) for v in out[k : k + 21]]
            tags.append((int(vals[0]), np.array(vals[1:9]).reshape(4, 2), _matrix(vals[9:21])))
            k += 21
        return tags
