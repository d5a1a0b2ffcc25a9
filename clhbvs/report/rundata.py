"""A run directory loaded for reporting: config, manifest, metrics and the decoded log."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from clhbvs.config import ConfigError, ExperimentConfig, build_config
from clhbvs.recording.mcap_log import read_log, read_metadata

LOG_NAME = "log.mcap"


class RunDirError(ValueError):
    """A run directory that is missing, incomplete or unreadable; the message names the file."""


@dataclass(frozen=True)
class RunData:
    path: Path
    config: ExperimentConfig
    manifest: dict
    metrics: dict
    tick: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]
    setup: dict[str, str]

    @property
    def label(self) -> str:
        e = self.config.estimator
        return {"composite": "CL-HBVS", "gradient": "adaptive HBVS (gradient)",
                "fixed": "calibrated (ViSP-style)"}[e.kind]

    @property
    def t(self) -> np.ndarray:
        return self.tick["t"]

    @property
    def theta_rel_error(self) -> np.ndarray:
        th = self.truth["theta"]
        return np.linalg.norm(self.tick["theta_hat"] - th, axis=1) / np.linalg.norm(th, axis=1)


def load_run(path: str | Path) -> RunData:
    path = Path(path)
    if not path.is_dir():
        raise RunDirError(f"{path}: no such run directory")
    files = {n: path / n for n in ("config.yaml", "manifest.json", LOG_NAME)}
    for name, f in files.items():
        if not f.is_file():
            raise RunDirError(f"{f}: missing ({path} is not a complete run directory)")
    try:
        cfg = build_config(yaml.safe_load(files["config.yaml"].read_text()), str(files["config.yaml"]))
    except (ConfigError, yaml.YAMLError) as exc:
        raise RunDirError(f"{files['config.yaml']}: {exc}") from None
    try:
        manifest = json.loads(files["manifest.json"].read_text())
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{files['manifest.json']}: not valid JSON ({exc})") from None
    try:
        log = read_log(files[LOG_NAME])
        meta = read_metadata(files[LOG_NAME])
    except Exception as exc:  # mcap raises several types for damaged files
        raise RunDirError(f"{files[LOG_NAME]}: cannot be read ({type(exc).__name__}: {exc})") from None
    metrics_file = path / "metrics.json"
    metrics = json.loads(metrics_file.read_text()) if metrics_file.is_file() else {}
    tick, truth = log["/clhbvs/tick"], log["/clhbvs/ground_truth"]
    if len(tick["t"]) == 0:
        raise RunDirError(f"{files[LOG_NAME]}: holds no control tick")
    return RunData(path, cfg, manifest, metrics, tick, truth, meta.get("setup", {}))
