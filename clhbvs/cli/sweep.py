"""``clhbvs sweep``: every unfinished job of a sweep (sweep.run_sweep), then its report
(report.sweep_report.aggregate)."""

from __future__ import annotations

import time
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from clhbvs.cli.common import fail
from clhbvs.report.sweep_costs import hms


class Backend(str, Enum):
    process = "process"
    ray = "ray"


def sweep(
    sweep_file: Annotated[Path, typer.Argument(help="Sweep file (YAML).")],
    workers: Annotated[int, typer.Option("--workers", "-j", min=1, help="Parallel jobs.")] = 2,
    backend: Annotated[Backend, typer.Option(help="process (local) or ray.")] = Backend.process,
    address: Annotated[str | None, typer.Option(help="Ray cluster address.")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Sweep directory.")] = None,
    no_plots: Annotated[bool, typer.Option("--no-plots", help="Skip the plots.")] = False,
    yes: Annotated[bool, typer.Option("--yes", help="Run a sweep of many jobs.")] = False,
) -> None:
    """Run every unfinished job of a sweep (resumable), then write sweep.csv, summary.md and
    plots into the sweep directory (default runs/sweeps/<name>/)."""
    from clhbvs.options import ConfigError
    from clhbvs.report.sweep_report import aggregate
    from clhbvs.sweep import CONFIRM_JOBS, JOBS_DIR, job_done, load_sweep, run_sweep, stale_job_dirs

    try:
        spec, jobs = load_sweep(sweep_file, None if yes else CONFIRM_JOBS)
    except ConfigError as exc:
        fail(str(exc))
    out = _sweep_dir(spec.name or sweep_file.stem, sweep_file, out)
    n_todo = sum(not job_done(out / JOBS_DIR / j.id) for j in jobs)
    stale = stale_job_dirs(out, jobs)
    if stale:
        typer.echo(
            f"warning: {len(stale)} job directories in {out / JOBS_DIR} belong to no job of this "
            "sweep (the sweep file, or the config fields of this clhbvs version, changed since "
            "they ran); they are kept but left out of sweep.csv. --out DIR starts afresh.",
            err=True,
        )
    workers = max(1, min(workers, n_todo))  # no idle processes
    typer.echo(f"{len(jobs)} jobs, {n_todo} to run on {workers} worker(s)", err=True)
    if 0 < n_todo < len(jobs):
        typer.echo(f"{len(jobs) - n_todo} of {len(jobs)} jobs already done: resuming", err=True)
    try:
        jobs, ran = run_sweep(
            sweep_file, out, workers, backend.value, address, _reporter(n_todo), (spec, jobs)
        )
    except ConfigError as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        done = sum(job_done(out / JOBS_DIR / j.id) for j in jobs)
        typer.echo(
            f"interrupted: {done} of {len(jobs)} jobs done; the same command resumes", err=True
        )
        raise typer.Exit(130) from None
    typer.echo(f"{len(jobs)} jobs, {len(ran)} run now, {len(jobs) - len(ran)} already done")
    if not no_plots:
        typer.echo(f"plots: reading the logs of {len(jobs)} jobs …", err=True)
    aggregate(out, plots=not no_plots)
    typer.echo((out / "summary.md").read_text(encoding="utf-8"))
    typer.echo(str(out))


def _sweep_dir(name: str, sweep_file: Path, out: Path | None) -> Path:
    """The sweep's directory: ``out``, or runs/sweeps/<name> (exit 2 when the file has no
    ``name:`` and its file name is none); one that holds another sweep is refused (exit 2)."""
    import json

    from clhbvs.sweep.spec import is_sweep_name

    if out is None:
        if not is_sweep_name(name):
            fail(
                f"{sweep_file}: no name: and its file name {name!r} is not one (letters, digits, "
                "_ . -): give the sweep a name:"
            )
        out = Path("runs") / "sweeps" / name
    try:
        held = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
        other = held["spec"].get("name") or Path(held["sweep_file"]).stem
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return out  # no sweep there yet (or a damaged record: the run rewrites it)
    if other != name:
        fail(
            f"--out {out} holds the sweep {other!r} (its sweep.json, from {held['sweep_file']}); "
            f"a sweep directory is one sweep's: give {name!r} another --out"
        )
    return out


def _reporter(n_todo: int):
    """A line per finished job, with the time elapsed and left."""
    count, t0 = {"n": 0}, time.monotonic()

    def on_done(job, metrics) -> None:
        count["n"] += 1
        n, dt = count["n"], time.monotonic() - t0
        err = metrics.get("theta_rel_error_final")
        err = f"{100 * err:.3g} %" if isinstance(err, float) else "—"
        left = f", ≈ {hms(dt / n * (n_todo - n))} left" if n < n_todo else ""
        why = f" ({metrics.get('reason')})" if metrics.get("status") == "failed" else ""
        typer.echo(
            f"[{n}/{n_todo}] job {job.id} {metrics.get('status')}{why}: final ‖θ̃‖/‖θ‖ {err} "
            f"({hms(dt)} elapsed{left})",
            err=True,
        )

    return on_done
