"""A run directory loaded for reporting: config, manifest, metrics and the decoded log."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from clhbvs.bound_metrics import bound_inputs
from clhbvs.config import ConfigError, ExperimentConfig
from clhbvs.config_io import read_text, run_config
from clhbvs.estimators import ESTIMATORS
from clhbvs.metrics import compute_metrics, theta_ref_from_setup
from clhbvs.recording import topics
from clhbvs.recording.mcap_log import read_log, read_metadata
from clhbvs.recording.salvage import salvage
from clhbvs.rundir import RunDirError, read_manifest

LOG_NAME = "log.mcap"
SALVAGED_NAME = "log.salvaged.mcap"


@dataclass(frozen=True)
class RunData:
    path: Path
    config: ExperimentConfig
    manifest: dict
    metrics: dict
    tick: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]
    setup: dict[str, str]
    notes: list[str] = field(default_factory=list)  # e.g. what salvaging a damaged log lost

    @property
    def label(self) -> str:
        e = self.config.estimator
        base = ESTIMATORS[e.kind].label
        if (
            self.config.calibration.method == "visp"
            and self.config.calibration.source == "procedure"
        ):
            # D̂_r from ViSP's calibration (compare --visp): "calibrated (ViSP 3.5)"
            visp = base.replace("ViSP-style", "ViSP 3.5")
            base = visp if visp != base else f"{base}, D̂_r by ViSP 3.5"
        extras = [
            name
            for on, name in (
                (e.window == "excitation", "excitation window"),
                (e.scale_recovery, "scale recovery"),
                (e.change_detection, "change detection"),
            )
            if on
        ]
        return base + "".join(f" + {x}" for x in extras)

    def computed_metrics(self) -> dict:
        """metrics.json's content computed afresh from the decoded log (and its set-up)."""
        log = {topics.TICK: self.tick, topics.GROUND_TRUTH: self.truth}
        bound = bound_inputs(self.setup, self.config)
        return compute_metrics(log, theta_ref_from_setup(self.setup), bound)

    @property
    def t(self) -> np.ndarray:
        return self.tick["t"]

    @property
    def theta_rel_error(self) -> np.ndarray:
        th = self.truth["theta"]
        return np.linalg.norm(self.tick["theta_hat"] - th, axis=1) / np.linalg.norm(th, axis=1)


def _read_salvaged(path: Path, log_path: Path) -> tuple[dict, dict, str]:
    """The damaged log read through a salvaged copy: kept beside it as log.salvaged.mcap, or,
    where the run directory cannot be written (read-only), a private copy not kept."""
    import errno
    import tempfile

    salvaged = path / SALVAGED_NAME
    if salvaged.is_symlink():  # a link planted there is removed, not written through
        salvaged.unlink()
    tmp = path / f".{SALVAGED_NAME}.tmp"
    try:
        try:
            report = salvage(log_path, tmp)  # a full disk leaves no partial copy behind
            tmp.replace(salvaged)
        finally:
            tmp.unlink(missing_ok=True)
    except OSError as exc:
        if exc.errno not in (errno.EROFS, errno.EACCES, errno.EPERM):
            raise
        with tempfile.TemporaryDirectory(prefix="clhbvs-salvaged-") as private:
            copy = Path(private) / SALVAGED_NAME
            report = salvage(log_path, copy)
            log, meta = read_log(copy), read_metadata(copy)
        why = f"{path} cannot be written ({exc.strerror})"
        return log, meta, f"{report.summary()}; read through a private salvaged copy ({why})"
    note = f"{report.summary()}; using the salvaged copy {salvaged}"
    return read_log(salvaged), read_metadata(salvaged), note


def load_run(path: str | Path) -> RunData:
    path = Path(path)
    if not path.is_dir():
        raise RunDirError(f"{path}: no such run directory")
    files = {n: path / n for n in ("config.yaml", "manifest.json", LOG_NAME)}
    for f in files.values():
        if not f.is_file():
            raise RunDirError(f"{f}: missing ({path} is not a complete run directory)")
    try:
        cfg = run_config(yaml.safe_load(read_text(files["config.yaml"])), str(files["config.yaml"]))
    except (ConfigError, yaml.YAMLError) as exc:
        raise RunDirError(f"{files['config.yaml']}: {exc}") from None
    manifest = read_manifest(path)
    notes: list[str] = []
    log_path = files[LOG_NAME]
    try:
        log, meta = read_log(log_path), read_metadata(log_path)
    except Exception as exc:  # mcap raises several types for damaged or unfinished files
        try:
            log, meta, note = _read_salvaged(path, log_path)
        except Exception as exc2:
            raise RunDirError(
                f"{log_path}: cannot be read ({type(exc).__name__}: {exc}) and "
                f"nothing could be salvaged ({type(exc2).__name__}: {exc2})"
            ) from None
        notes.append(note)
    metrics_file = path / "metrics.json"
    metrics: dict = {}
    if metrics_file.is_file():
        try:
            metrics = json.loads(metrics_file.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            notes.append(f"{metrics_file}: not valid JSON ({exc}); metrics recomputed from the log")
        if not isinstance(metrics, dict):
            notes.append(f"{metrics_file}: not a JSON object; metrics recomputed from the log")
            metrics = {}
    tick, truth = log[topics.TICK], log[topics.GROUND_TRUTH]
    if len(tick["t"]) == 0:
        raise RunDirError(f"{files[LOG_NAME]}: holds no control tick")
    n = min(len(tick["t"]), len(truth["t"]))  # a cut log may end between the two channels
    tick = {k: v[:n] for k, v in tick.items()}
    truth = {k: v[:n] for k, v in truth.items()}
    return RunData(path, cfg, manifest, metrics, tick, truth, meta.get("setup", {}), notes)
