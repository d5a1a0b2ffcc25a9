"""Readable labels for swept config paths in figures: ``camera.pixel_noise_std_px`` = 0.5 reads
"pixel noise std 0.5 px", ``estimator.kind`` = "ml" reads "estimator: ml"."""

from __future__ import annotations

import json

UNITS = {"px": "px", "s": "s", "m": "m", "deg": "°", "rad": "rad", "hz": "Hz", "ppm": "ppm"}


def _parts(path: str) -> tuple[str, str]:
    """(name, unit) of a config path's last field."""
    parts = path.split(".")
    if parts[-1] == "kind" and len(parts) > 1:
        return parts[-2], ""
    words = parts[-1].split("_")
    unit = UNITS.get(words[-1], "") if len(words) > 1 else ""
    return " ".join(words[:-1] if unit else words), unit


def field_label(path: str) -> str:
    """An axis title: ``pixel noise std (px)``."""
    if path == "case":
        return "case"
    name, unit = _parts(path)
    return f"{name} ({unit})" if unit else name


def value_label(path: str, value_json: str, short: bool = False) -> str:
    """A swept value (as sweep.json holds it, JSON text): ``pixel noise std 0.5 px``, ``kind
    ml`` → ``estimator: ml``, a case by its name; ``short``: the value alone (``0.5``)."""
    value = json.loads(value_json)
    text = (
        f"{value:g}"
        if isinstance(value, int | float) and not isinstance(value, bool)
        else str(value)
    )
    if path == "case" or short:
        return text
    name, unit = _parts(path)
    if path.endswith(".kind"):
        return f"{name}: {text}"
    return f"{name} {text}" + (f" {unit}" if unit else "")
