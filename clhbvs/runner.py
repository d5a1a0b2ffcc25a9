"""Run an experiment into a run directory: config, manifest, log.mcap, metrics.json."""

from __future__ import annotations

import errno
import json
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import yaml

from clhbvs import __version__
from clhbvs.bound_metrics import bound_inputs
from clhbvs.calibration.cache import cache_pin
from clhbvs.cameras import CAMERA_MODELS
from clhbvs.config import ExperimentConfig, config_to_yaml
from clhbvs.config_io import run_config
from clhbvs.experiment import Setup, run_experiment
from clhbvs.metrics import LOGGED_FIELDS, compute_metrics, theta_ref_from_setup
from clhbvs.options import ConfigError
from clhbvs.ownership import own_run
from clhbvs.recording.foxglove_live import FoxgloveLive
from clhbvs.recording.mcap_log import McapLog, read_log, read_metadata
from clhbvs.recording.records import TickRecord
from clhbvs.recording.rerun_child import RerunInChild, Stream, tee
from clhbvs.recording.sink import FanOut, Sink
from clhbvs.rundir import (
    atomic_write_json,
    atomic_write_text,
    create_run_dir,
    new_manifest,
    read_manifest,
)

LOG_NAME = "log.mcap"
RRD_NAME = "recording.rrd"
WALL_CLOCK_FIELDS = ("started_utc", "started_unix", "finished_utc", "wall_time_s", "host")


# how a run was launched: manifest.json keeps it, the log does not (same experiment, same bytes)
LAUNCH_FIELDS = ("command", "config_file", "overrides", "tags")


def log_manifest(manifest: dict) -> dict:
    """The manifest as stored in the MCAP: no wall-clock or host fields and nothing of how the
    run was launched (the log's bytes depend on the resolved experiment only), no dirty diff
    (it can be large; manifest.json keeps it)."""
    drop = (*WALL_CLOCK_FIELDS, *LAUNCH_FIELDS, "calibration_cache")  # a path of this machine
    out = {k: v for k, v in manifest.items() if k not in drop}
    if isinstance(out.get("git"), dict):
        out["git"] = {k: v for k, v in out["git"].items() if k != "diff"}
    return out


class RunNotStarted(RuntimeError):
    """A stop was requested (SIGINT/SIGTERM) before the run directory was made: none is."""


LIVE_FLUSH_S = 0.5  # a live view is sent the buffered ticks twice a second (wall time)
# after the run, a live view gets this long to take the rest (one that went away mid-run would
# hold the run for ever; `clhbvs run` checks that one listens before it starts)
LIVE_CLOSE_TIMEOUT_S = 120.0


@dataclass(frozen=True)
class Live:
    """Stream the Rerun recording to ``connect`` (a gRPC URL) while the run goes on, and pace
    the simulation at real time if ``realtime``. The run directory is the same either way."""

    connect: str | None = None
    realtime: bool = False
    foxglove: Any = None  # a recording.foxglove_live.FoxgloveServer: the log served as it runs
    gone: Any = None  # () → why the viewer ``connect`` streams to is gone ('' while it is there)


class RealTimePacer(Sink):
    """Holds each tick back until its simulated time has passed on the wall clock."""

    def __init__(self):
        self.wall0: float | None = None

    def write(self, record) -> None:
        if type(record) is not TickRecord:
            return
        now = time.perf_counter()
        if self.wall0 is None:
            self.wall0 = now - record.t
        ahead = self.wall0 + record.t - now
        if ahead > 0:
            time.sleep(ahead)

    def close(self) -> None:
        pass


def run_to_dir(
    cfg: ExperimentConfig,
    setup: Setup,
    runs_root: str | Path,
    config_path: str = "",
    overrides: list[str] | None = None,
    progress: Callable[[float], None] | None = None,
    rerun: bool = True,
    stop: StopOnSignals | None = None,
    live: Live | None = None,
    tags: list[str] | None = None,
) -> tuple[Path, dict]:
    """Create the run directory, simulate, write metrics. Returns (dir, metrics). ``setup``:
    ``setup.build_setup(cfg)``, which makes every check before anything is written.

    ``stop`` (entered by the caller, so that it covers everything from here on): a signal
    before the directory exists raises RunNotStarted, nothing written; one during the run ends
    it ``interrupted``; one after the last tick lets the metrics finish (the caller sees it in
    ``stop.requested()``). A directory, once made, is always left complete."""
    if stop is not None and (why := stop.requested()):
        raise RunNotStarted(f"{why} before the run started: nothing was written")
    run_dir = create_run_dir(runs_root, cfg.name)
    metrics = _simulate_into(
        cfg, setup, run_dir, config_path, overrides, progress, rerun, stop=stop, live=live,
        tags=tags,
    )  # fmt: skip
    return run_dir, metrics


def run_into_dir(cfg: ExperimentConfig, setup: Setup, run_dir: Path, rerun: bool = False) -> dict:
    """Like run_to_dir into a given directory (a sweep job's), replacing any partial content."""
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    return _simulate_into(
        cfg, setup, run_dir, "", [], None, rerun, command=["clhbvs", "sweep", "job", run_dir.name]
    )


def _open_logs(cfg, setup, run_dir: Path, rerun: bool, live: Live | None):
    """(log.mcap's McapLog, the Rerun recorder's process (or None), what to wait for with its
    name, every sink in closing order), the log's config and set-up metadata written."""
    images = CAMERA_MODELS[cfg.camera.model].images
    # recording.rrd and a live stream: written by a process of their own, from the log's
    # messages (one that fails costs itself alone; the file is complete before the stream is
    # waited for)
    waits: list[tuple[str, Callable[[], str]]] = []
    stream = None
    if live is not None and live.connect:
        stream = Stream(live.connect, LIVE_FLUSH_S, LIVE_CLOSE_TIMEOUT_S, live.gone)
    child = None
    if rerun:
        child = RerunInChild(run_dir / RRD_NAME, cfg, setup, run_dir.name, stream=stream)
        waits.append((str(run_dir / RRD_NAME), child.wait_file if stream else child.wait))
    elif stream is not None:
        child = RerunInChild(None, cfg, setup, run_dir.name, *stream)
    if stream is not None:
        assert child is not None
        waits.append((f"the live stream to {stream.connect}", child.wait))
    foxglove = FoxgloveLive(live.foxglove) if live is not None and live.foxglove else None
    give = tee([r for r in (child, foxglove) if r is not None])
    log = McapLog(
        run_dir / LOG_NAME,
        library=f"clhbvs/{__version__}",
        images=images,
        tee=give,
        live_plots=foxglove is not None,
    )
    if foxglove is not None:
        foxglove.start(log)
    sinks: list[Sink] = [log, *([child] if child is not None else [])]  # closed in this order
    if live is not None and live.realtime:
        sinks.append(RealTimePacer())
    log.add_metadata("config", {"yaml": config_to_yaml(cfg)})
    lab = setup.lab
    log.add_metadata(
        "setup",
        {
            "d34_used": repr(lab.d34),
            "D_ref": json.dumps(lab.D_ref.tolist()),
            "p_ref": json.dumps(lab.p_ref.tolist()),
            "n_r": json.dumps(lab.n_r.tolist()),
            "K": json.dumps(lab.K.tolist()),
        },
    )
    return log, child, waits, sinks


def _simulate_into(
    cfg, setup, run_dir, config_path, overrides, progress, rerun, command=None, stop=None,
    live=None, tags=None,
) -> dict:  # fmt: skip
    """The run owns its directory from before its first file to its metrics (ownership.py):
    salvage, metrics and plot refuse it meanwhile."""
    with own_run(run_dir, "clhbvs run"):
        args = (config_path, overrides, progress, rerun, command, stop, live, tags)
        return _simulate_owned(cfg, setup, run_dir, *args)


def _simulate_owned(
    cfg, setup, run_dir, config_path, overrides, progress, rerun, command, stop, live, tags
) -> dict:
    # signals are taken from before the manifest says running: one that comes while the logs
    # open ends the run interrupted at its first tick, its directory complete
    with stop or StopOnSignals() as own:
        manifest = new_manifest(config_path, overrides or [], cfg.seed, command, tags)
        if pin := cache_pin(cfg):  # the procedure calibration's cache entry D̂_r came from
            manifest["calibration_cache"] = pin
        atomic_write_text(run_dir / "config.yaml", config_to_yaml(cfg))
        atomic_write_json(run_dir / "manifest.json", manifest)
        log, child, waits, sinks = _open_logs(cfg, setup, run_dir, rerun, live)
        wall0 = time.perf_counter()
        status, reason, full, result = "failed", "the run did not start", None, None
        try:
            result = run_experiment(cfg, FanOut(sinks), setup, progress, own.requested)
            status, reason = result.status, result.reason
        except Exception as exc:
            status, reason = "failed", f"{type(exc).__name__}: {exc}"
            if not (isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT)):
                raise
            full = exc  # a full disk ends the run; the manifest gets its reason below
        finally:
            wall = time.perf_counter() - wall0
            manifest.update(
                status=status,
                reason=reason,
                wall_time_s=wall,
                finished_utc=datetime.now(UTC).isoformat(),
            )
            try:
                # wall-clock and host fields stay out of the log so that it is byte-reproducible
                if result is not None and result.learnt is not None:
                    log.add_metadata("learnt", result.learnt)
                log.add_metadata("manifest", {"json": json.dumps(log_manifest(manifest))})
                FanOut(sinks).close()
            except OSError as exc:  # a full disk: the log is left unfinished, for salvage
                full = full or exc
            if full is not None:  # also when it filled while the log was being finished
                manifest.update(status="failed", reason=_disk_full_reason(full))
            marked = True
            try:
                atomic_write_json(run_dir / "manifest.json", manifest)
            except OSError as exc:
                full, marked = full or exc, False
    metrics = None
    try:
        if full is not None:
            raise DiskFull(run_dir, full, marked)
        metrics = metrics_for_run(run_dir)  # while the recording is finished
        return metrics
    finally:
        if child is not None:
            child.finish(metrics)  # its results panel
        for name, wait in waits:
            if why := wait():
                print(f"warning: {name}: {why}", file=sys.stderr)


def _disk_full_reason(exc: OSError) -> str:
    return f"disk full ({exc.strerror}): the log stops there (`clhbvs salvage` recovers it)"


class DiskFull(OSError):
    """The disk filled up during a run: the run stopped, marked failed where that could still be
    written, its log unfinished (salvageable)."""

    def __init__(self, run_dir: Path, cause: OSError, marked: bool):
        super().__init__(cause.errno, cause.strerror)
        self.run_dir, self.cause, self.marked = run_dir, cause, marked

    def __str__(self) -> str:
        state = (
            "is marked failed in its manifest"
            if self.marked
            else "could not be marked (no space for its manifest either, which says running)"
        )
        return (
            f"{self.run_dir}: the disk is full ({self.strerror}); the run stopped and {state}; "
            f"once there is space, `clhbvs salvage {self.run_dir}` recovers its log"
        )


class StopOnSignals:
    """SIGINT / SIGTERM set a flag that the loop checks every tick (so the log is finished
    cleanly) instead of raising at an arbitrary point. Only in the main thread. Re-entrant: the
    handlers are installed by the outermost ``with`` and restored when it ends."""

    def __init__(self):
        self.signal: int | None = None
        self._old: dict = {}
        self._depth = 0

    def requested(self) -> str | None:
        return None if self.signal is None else signal.Signals(self.signal).name

    def _handler(self, signum, frame) -> None:
        self.signal = signum

    def __enter__(self) -> StopOnSignals:
        self._depth += 1
        if self._depth == 1 and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        self._depth -= 1
        if self._depth == 0:
            for sig, old in self._old.items():
                signal.signal(sig, old)
            self._old = {}


def _bound(meta: dict, log_path: Path):
    """The CRLB's inputs from the log's metadata (None when its config cannot be read)."""
    try:
        cfg = run_config(yaml.safe_load(meta["config"]["yaml"]), str(log_path))
    except (KeyError, yaml.YAMLError, ConfigError):
        return None
    return bound_inputs(meta.get("setup", {}), cfg, meta.get("learnt"))


def metrics_for_run(run_dir: str | Path) -> dict:
    """(Re)compute metrics.json from the run's log and manifest alone."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    log_path = run_dir / LOG_NAME
    meta = read_metadata(log_path)
    setup = meta.get("setup", {})
    metrics = {
        "status": manifest.get("status"),
        "reason": manifest.get("reason", ""),
        "wall_time_s": manifest.get("wall_time_s"),
        "d34_used": float(meta["setup"]["d34_used"]),
        **compute_metrics(
            read_log(log_path, only=LOGGED_FIELDS),
            theta_ref_from_setup(setup),
            _bound(meta, log_path),
        ),
    }
    if metrics["wall_time_s"]:
        metrics["real_time_factor"] = metrics["sim_duration_s"] / metrics["wall_time_s"]
    atomic_write_json(run_dir / "metrics.json", metrics)
    return metrics


def salvage_run(run_dir: str | Path):
    """`clhbvs salvage`: recover a killed or damaged run's log in place and recompute its
    metrics.json. Returns (report, outcome: intact | empty | salvaged)."""
    from clhbvs.recording.salvage import salvage_run_dir

    with own_run(run_dir, "clhbvs salvage"):  # not a run still going, not two at once
        report, outcome = salvage_run_dir(run_dir, LOG_NAME)
        if outcome == "salvaged":
            metrics_for_run(run_dir)
    return report, outcome
