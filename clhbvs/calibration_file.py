"""calibration.yaml: the file `clhbvs calibrate` writes and `calibration.file` reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from clhbvs.rundir import atomic_write_text


def write_calibration_file(path: str | Path, doc: dict) -> None:
    """Write the calibration document (``D_ref`` (3, 4) and what made it) atomically."""
    atomic_write_text(path, yaml.safe_dump(doc, sort_keys=False))


def load_calibration(path: str | Path) -> np.ndarray:
    """D_ref (3, 4) from a calibration.yaml; ValueError names the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: calibration file not found")
    try:
        doc = yaml.safe_load(path.read_text())
        D = np.array(doc["D_ref"], float)
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a calibration file ({type(exc).__name__}: {exc})") from None
    if D.shape != (3, 4) or not np.all(np.isfinite(D)):
        raise ValueError(f"{path}: D_ref must be 3×4 finite numbers, got shape {D.shape}")
    return D
