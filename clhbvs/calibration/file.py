"""calibration.yaml: the file `clhbvs calibrate` writes and `calibration.file` reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from clhbvs.options import ConfigError
from clhbvs.rundir import atomic_write_text
from clhbvs.yaml_io import parse_yaml, read_text  # the configs' caps: size, depth, keys


def write_calibration_file(path: str | Path, doc: dict) -> None:
    """Write the calibration document (``D_ref`` (3, 4) and what made it) atomically."""
    atomic_write_text(path, yaml.safe_dump(doc, sort_keys=False))


def load_calibration(path: str | Path) -> np.ndarray:
    """D_ref (3, 4) from a calibration.yaml; ValueError names the file and the problem."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: calibration file not found")
    if not path.is_file():  # a FIFO, /dev/zero, a directory: never read
        raise ValueError(f"{path}: not a regular file")
    try:
        doc = parse_yaml(read_text(path), str(path))
    except ConfigError as exc:
        raise ValueError(str(exc)) from None
    try:
        D = np.array(doc["D_ref"], float)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"{path}: not a calibration file ({type(exc).__name__}: {exc})") from None
    if D.shape != (3, 4) or not np.all(np.isfinite(D)):
        raise ValueError(f"{path}: D_ref must be 3×4 finite numbers, got shape {D.shape}")
    check_extrinsics(D, str(path))
    return D


ORTHONORMAL_TOL = 1e-3  # ‖RᵀR − I‖ a calibrated rotation block may show (rounding, a fit)


def check_extrinsics(D: np.ndarray, source: str) -> None:
    """D = [R_cam_base, t_cam_base] must be a camera pose: R a rotation (orthonormal within
    ORTHONORMAL_TOL, det +1) and d34 > 0 (the base origin in front of the camera, as the robot
    must be for the camera to see its hand). ValueError names the source and the defect."""
    R = D[:, :3]
    dev = float(np.linalg.norm(R.T @ R - np.eye(3)))
    if dev > ORTHONORMAL_TOL:
        raise ValueError(
            f"{source}: D_ref's rotation block is not a rotation (‖RᵀR − I‖ = {dev:.3g} > "
            f"{ORTHONORMAL_TOL:g})"
        )
    if np.linalg.det(R) < 0:
        raise ValueError(f"{source}: D_ref's rotation block is a reflection (det < 0)")
    if D[2, 3] <= 0:
        raise ValueError(
            f"{source}: d34 = {D[2, 3]:.4g} ≤ 0 puts the robot's base behind the camera"
        )
