"""Procedure calibrations kept per lab: a calibration is run once for a given lab and code, and
read back afterwards. The key is a hash of what produced it: the config fields the procedure
reads and the source of every module it runs (a change of the calibration's code is a new
entry, never a stale one)."""

from __future__ import annotations

import ast
import hashlib
import json
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from clhbvs.calibration.file import load_calibration
from clhbvs.calibration.procedure import calibrate, write_calibration
from clhbvs.config import ExperimentConfig
from clhbvs.lab import Intrinsics
from clhbvs.options import ConfigError
from clhbvs.world import World

PACKAGE = Path(__file__).resolve().parent.parent


def cache_dir() -> Path:
    """Where procedure calibrations are kept: $CLHBVS_CACHE, else .clhbvs-cache/ here."""
    return Path(os.environ.get("CLHBVS_CACHE", ".clhbvs-cache")) / "calibrations"


def _module_file(name: str) -> Path | None:
    rel = Path(*name.split(".")[1:])
    for p in (PACKAGE / rel.with_suffix(".py"), PACKAGE / rel / "__init__.py"):
        if p.is_file():
            return p
    return None


@lru_cache(maxsize=None)
def code_digest(module: str = "clhbvs.calibration.procedure") -> str:
    """sha256 over the source of ``module`` and of every clhbvs module it imports, at any
    depth (what the procedure runs)."""
    todo, seen, h = [module], set(), hashlib.sha256()
    while todo:
        name = todo.pop()
        path = _module_file(name)
        if name in seen or path is None:
            continue
        seen.add(name)
        source = path.read_bytes()
        h.update(name.encode() + b"\0" + source)
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("clhbvs"):
                mod = node.module or ""
                todo += [mod] + [f"{mod}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                todo += [a.name for a in node.names if a.name.startswith("clhbvs")]
    return h.hexdigest()


def lab_key(cfg: ExperimentConfig) -> str:
    """What a calibration depends on: the camera, the robot, the calibration settings, the
    start of the trajectory, the physics rate and the seed (the arm's offsets), and the code
    that computes it."""
    lab = {
        "camera": cfg.camera.model_dump(mode="json"),
        "robot": cfg.robot.model_dump(mode="json"),
        "calibration": cfg.calibration.model_dump(mode="json"),
        "start": cfg.trajectory.waypoints[0].model_dump(mode="json"),
        "physics_hz": cfg.physics_hz,
        "seed": cfg.seed,
        "code": code_digest(),
    }
    return hashlib.sha256(json.dumps(lab, sort_keys=True).encode()).hexdigest()[:16]


def procedure_calibration(
    cfg: ExperimentConfig, world: World, intrinsics: Intrinsics, P_tag: np.ndarray
) -> np.ndarray:
    """D̂_r from `clhbvs calibrate`'s procedure run in this lab (rendered images with the
    configured sensor effects, K̂, joint noise and offsets), once per lab: cached by lab_key."""
    path = cache_dir() / f"{lab_key(cfg)}.yaml"
    if path.is_file():
        return load_calibration(path)
    try:
        result = calibrate(cfg, world, intrinsics, P_tag)
    except RuntimeError as exc:
        raise ConfigError(f"calibration.source: procedure: {exc}") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    write_calibration(path, result, cfg, result.errors_against(world.D))
    return result.D
