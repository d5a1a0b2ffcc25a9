"""Run directories: unique creation, atomic JSON/text writes, the manifest."""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import secrets
import socket
import subprocess
import sys
import time
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

MAX_DIFF_CHARS = 200_000
PACKAGES = (
    "clhbvs",
    "numpy",
    "scipy",
    "pybullet",
    "mcap",
    "pydantic",
    "typer",
    "rerun-sdk",
    "opencv-python-headless",
)


class RunsDirError(ValueError):
    """The runs directory cannot hold a new run; the message names it and why."""


def create_run_dir(root: str | Path, name: str) -> Path:
    """runs/<name>-<UTC timestamp>-<random suffix>/, created exclusively (never reused)."""
    root = Path(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        why = "it is a file" if root.is_file() else (exc.strerror or str(exc))
        raise RunsDirError(f"--runs-dir {root}: cannot hold run directories ({why})") from None
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    for _ in range(100):
        path = root / f"{name}-{stamp}-{secrets.token_hex(3)}"
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
        except OSError as exc:
            raise RunsDirError(
                f"--runs-dir {root}: cannot create {path.name} ({exc.strerror})"
            ) from None
    raise RuntimeError(f"could not create a unique run directory under {root}")


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write via a temp file in the same directory, fsync, then rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:  # a full disk, a signal: no temp file left behind, the old file kept
        tmp.unlink(missing_ok=True)
        raise


def finite_json(obj):
    """``obj`` with every NaN or infinite float replaced by None (JSON has no such numbers:
    an undefined metric, e.g. a bound from a single tick, is null)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    return obj


class RunDirError(ValueError):
    """A run directory that is missing, incomplete or unreadable; the message names the file."""


def read_manifest(run_dir: str | Path) -> dict:
    """A run's manifest.json, which must be a JSON object (RunDirError naming it otherwise)."""
    path = Path(run_dir) / "manifest.json"
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise RunDirError(f"{path}: cannot be read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise RunDirError(f"{path}: a JSON object expected, got a {type(manifest).__name__}")
    return manifest


def atomic_write_json(path: str | Path, obj) -> None:
    """Valid JSON (non-finite floats as null), written atomically."""
    text = json.dumps(finite_json(obj), indent=2, sort_keys=False, allow_nan=False)
    atomic_write_text(path, text + "\n")


GIT = ["git", "--no-optional-locks"]  # status never takes .git/index.lock (a killed run's
# git would leave it behind, and the user's next git command would refuse to run)


def _git_info() -> dict:
    repo = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(
            [*GIT, "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, timeout=5
        ).stdout.strip()
        dirty = subprocess.run(
            [*GIT, "status", "--porcelain", "--untracked-files=no"],
            cwd=repo,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
        diff = (
            subprocess.run(
                [*GIT, "diff", "HEAD"], cwd=repo, capture_output=True, text=True, timeout=10
            ).stdout
            if dirty
            else ""
        )
        if len(diff) > MAX_DIFF_CHARS:
            diff = diff[:MAX_DIFF_CHARS] + f"\n… (cut at {MAX_DIFF_CHARS} characters)\n"
        return {"commit": commit or None, "dirty": bool(dirty), "diff": diff}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def package_versions() -> dict:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


def new_manifest(
    config_path: str,
    overrides: list[str],
    seed: int,
    command: list[str] | None = None,
    tags: list[str] | None = None,
) -> dict:
    return {
        "status": "running",
        "command": list(sys.argv if command is None else command),
        "config_file": str(config_path),
        "overrides": list(overrides),
        "tags": list(tags or []),
        "seed": seed,
        "git": _git_info(),
        "packages": package_versions(),
        "host": {
            "name": socket.gethostname(),
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
        },
        "started_utc": datetime.now(UTC).isoformat(),
        "started_unix": time.time(),
    }


def file_digest(path: str | Path) -> str:
    """sha256 of a file's bytes (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
