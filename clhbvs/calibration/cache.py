"""Procedure calibrations kept per lab: a calibration is run once for a given lab and code, and
read back afterwards. The key is a hash of what produced it: the config fields the procedure
reads and the source of every module it runs (a change of the calibration's code is a new
entry, never a stale one)."""

from __future__ import annotations

import ast
import hashlib
import json
import os
import sys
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
    """Where procedure calibrations are kept: $CLHBVS_CACHE, else .clhbvs-cache/ here
    (ConfigError naming the variable when it is empty or names something not a directory)."""
    value = os.environ.get("CLHBVS_CACHE")
    if value is not None and not value.strip():
        raise ConfigError(
            "CLHBVS_CACHE is set but empty: unset it (the cache is then .clhbvs-cache/ in the "
            "working directory) or name a directory"
        )
    root = Path(value or ".clhbvs-cache")
    if root.exists() and not root.is_dir():
        raise ConfigError(f"CLHBVS_CACHE={value}: not a directory")
    return root / "calibrations"


def _warn(msg: str) -> None:
    print(f"warning: {msg}", file=sys.stderr)


def entry_path(cfg: ExperimentConfig) -> Path:
    return cache_dir() / f"{lab_key(cfg)}.yaml"


def cache_pin(cfg: ExperimentConfig) -> dict | None:
    """The cache entry a run of ``cfg`` used (its path and sha256, for the manifest), None when
    its D̂_r does not come from the cache."""
    cal = cfg.calibration
    if cal.file is not None or cal.source != "procedure":
        return None
    path = entry_path(cfg)
    digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
    return {"entry": str(path.resolve()), "sha256": digest}


def _read_entry(path: Path) -> np.ndarray | None:
    """D̂_r of a cache entry that is what was written (its .sha256 beside it), else None with a
    warning (a changed, corrupt or unreadable entry is made again)."""
    digest = path.with_suffix(".sha256")
    try:
        data = path.read_bytes()
        pinned = digest.read_text(encoding="ascii").strip() if digest.is_file() else None
        if pinned != hashlib.sha256(data).hexdigest():
            _warn(f"{path}: changed since it was made (or made by an older clhbvs); made again")
            return None
        return load_calibration(path)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        _warn(f"{path}: unreadable ({type(exc).__name__}: {exc}); made again")
        return None


def _keep(path: Path, write) -> None:
    """Write the entry and its sha256 (a temp file, renamed); a cache that cannot be written
    costs the cache alone (a warning), not the run."""
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        digest = hashlib.sha256(tmp.read_bytes()).hexdigest()
        path.with_suffix(".sha256").write_text(digest + "\n", encoding="ascii")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        why = exc.strerror or exc
        _warn(
            f"{path.parent}: the calibration cannot be kept there ({why}); used for this run only"
        )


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
    path = entry_path(cfg)
    if path.is_file() and (D := _read_entry(path)) is not None:
        return D
    try:
        result = calibrate(cfg, world, intrinsics, P_tag)
    except RuntimeError as exc:
        raise ConfigError(f"calibration.source: procedure: {exc}") from None
    errors = result.errors_against(world.D)
    _keep(path, lambda tmp: write_calibration(tmp, result, cfg, errors))
    return result.D
