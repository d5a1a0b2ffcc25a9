"""The commands on run directories: ``metrics``, ``salvage``, ``plot``, ``compare``."""

from __future__ import annotations

import json
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from clhbvs.cli.common import (
    RunDirArg,
    fail,
    load_run_or_exit,
    not_in_use,
    owned,
    progress_printer,
)
from clhbvs.cli.index import WhereOpt, where_runs

TitlesOpt = Annotated[
    bool,
    typer.Option(
        "--titles/--no-titles", help="The figures' own titles (off: for a LaTeX caption)."
    ),
]


class FigureSize(str, Enum):
    column = "column"
    page = "page"


def _need_run_dir(run_dir: Path) -> None:
    from clhbvs.runner import LOG_NAME

    if not (run_dir / LOG_NAME).is_file() or not (run_dir / "manifest.json").is_file():
        fail(f"{run_dir}: not a run directory (needs manifest.json and {LOG_NAME})")


def metrics(run_dir: RunDirArg) -> None:
    """Recompute metrics.json of RUN_DIR from its log and print it. A damaged log is read
    through a salvaged copy, as `plot` does, and metrics.json is then left as it is."""
    _need_run_dir(run_dir)
    with owned(run_dir, "clhbvs metrics"):
        _metrics(run_dir)


def _metrics(run_dir: Path) -> None:
    from clhbvs.runner import metrics_for_run

    run = load_run_or_exit(run_dir)  # a bad manifest or config: exit 2, named
    if run.notes:  # the log on disk is damaged: report from the salvaged copy, write nothing
        for note in run.notes:
            typer.echo(f"warning: {note}", err=True)
        typer.echo(
            f"warning: {run_dir / 'metrics.json'} not rewritten; `clhbvs salvage {run_dir}` "
            "repairs the log",
            err=True,
        )
        typer.echo(json.dumps(run.computed_metrics(), indent=2))
        return
    typer.echo(json.dumps(metrics_for_run(run_dir), indent=2))


def salvage(run_dir: RunDirArg) -> None:
    """Recover a killed or damaged run: keep log.mcap as log.damaged.mcap, write every intact
    chunk into a new, indexed log.mcap, mark the manifest and recompute metrics.json."""
    from clhbvs.ownership import RunInUse
    from clhbvs.recording.salvage import DAMAGED_NAME
    from clhbvs.rundir import RunDirError
    from clhbvs.runner import LOG_NAME, salvage_run

    _need_run_dir(run_dir)
    try:
        report, outcome = salvage_run(run_dir)
    except (RunDirError, RunInUse) as exc:
        fail(str(exc))
    if outcome == "intact":
        typer.echo(report.summary() + ": nothing to do")
        return
    if outcome == "empty":
        fail(f"{run_dir / LOG_NAME}: nothing could be recovered ({report.stopped_at})", 1)
    typer.echo(report.summary())
    original = run_dir / DAMAGED_NAME
    typer.echo(f"wrote {run_dir / LOG_NAME} (the original is {original}) and metrics.json")


def plot(
    run_dir: RunDirArg,
    workers: Annotated[
        int,
        typer.Option(min=1, help="Processes drawing figures (at most one a figure and a core)."),
    ] = 2,
    size: Annotated[
        FigureSize,
        typer.Option(help="Print width: an IEEE column (3.5 in) or the page (7.16 in)."),
    ] = FigureSize.page,
    titles: TitlesOpt = True,
) -> None:
    """Draw Fig. 3, Fig. 4 (a)–(h), Fig. 5, extra panels and Table I into RUN_DIR/figures/
    (PNG and PDF at print size, fonts ≥ 8 pt; Fig. 4 is page-wide at either size)."""
    import time

    t0 = time.perf_counter()
    with owned(run_dir, "clhbvs plot"):
        _plot(run_dir, t0, workers, size, titles)


def _plot(run_dir: Path, t0: float, workers: int, size: FigureSize, titles: bool) -> None:
    import time

    from clhbvs.report.figures import plot_run

    run = load_run_or_exit(run_dir)
    for note in run.notes:
        typer.echo(f"warning: {note}", err=True)
    out = run_dir / "figures"
    if out.is_symlink():  # nothing is written through a link out of the directory
        fail(f"{out}: a symbolic link; remove it (figures are written into the run directory)")

    def drawn(task: str, k: int, n: int) -> None:
        elapsed = time.perf_counter() - t0
        typer.echo(f"[{k}/{n}] {task} ({elapsed:.1f} s)", err=True)

    try:
        files = plot_run(run, out, workers, size.value, drawn, titles)
    except KeyboardInterrupt:
        typer.echo(f"interrupted: {out} may hold only some of the figures", err=True)
        raise typer.Exit(130) from None
    typer.echo(f"{len(files)} files in {out} ({time.perf_counter() - t0:.1f} s)")


def _baselines(run, run_dir: Path, visp: bool = False) -> list:
    """The baselines' runs of ``run`` (made or reused; ``visp``: also the calibrated one on
    ViSP's calibration); a SIGINT/SIGTERM ends the baseline that runs (its directory complete,
    status interrupted) and then compare, exit 130: the same command resumes, reusing the
    baselines already completed."""
    from clhbvs.estimators import baseline_kinds
    from clhbvs.options import ConfigError
    from clhbvs.report.baselines import find_or_run_variant
    from clhbvs.runner import RunNotStarted, StopOnSignals

    variants: list[tuple[str, tuple[str, ...]]] = [
        (k, ()) for k in baseline_kinds() if k != run.config.estimator.kind
    ]
    if visp:
        if run.config.calibration.source != "procedure" or run.config.calibration.file:
            fail(
                f"--visp: {run_dir}'s D̂_r is not the procedure's (calibration.source: "
                "procedure, as configs/lab.yaml has it), so there is no calibration for ViSP "
                "to redo"
            )
        variants.append(("fixed", ("calibration.method=visp",)))
    out = []
    with StopOnSignals() as stop:
        for kind, extra in variants:
            typer.echo(f"{kind} baseline: looking for one beside {run_dir} …", err=True)
            duration = run.config.duration_s
            progress, bar = progress_printer("auto", False, f"{kind} baseline", duration)
            try:
                path, reused = find_or_run_variant(run_dir, kind, progress, stop, extra)
            except ConfigError as exc:
                fail(f"{kind} baseline of {run_dir}: {exc}")
            except RunNotStarted as exc:
                typer.echo(f"interrupted: {exc} (the {kind} baseline)", err=True)
                raise typer.Exit(130) from None
            finally:
                if bar is not None:
                    bar.stop()
            if stop.requested():
                typer.echo(
                    f"interrupted ({stop.requested()}): the {kind} baseline {path} ended there; "
                    "the same command resumes",
                    err=True,
                )
                raise typer.Exit(130)
            typer.echo(f"{'reusing' if reused else 'ran'} {kind} baseline: {path}")
            out.append(load_run_or_exit(path))
    return out


def compare(
    run_dirs: Annotated[
        list[Path] | None, typer.Argument(help="Run directories of one experiment.")
    ] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Output directory.")] = None,
    where: WhereOpt = None,
    runs_dir: Annotated[
        Path, typer.Option("--runs-dir", help="Where --where looks for runs.")
    ] = Path("runs"),
    titles: TitlesOpt = True,
    visp: Annotated[
        bool,
        typer.Option(
            "--visp",
            help="With one run of a procedure-calibrated lab: also the calibrated baseline on "
            "ViSP 3.5's calibration of the same images (`make visp`).",
        ),
    ] = False,
) -> None:
    """Compare runs — given, or found by --where as `clhbvs runs` finds them; with one run,
    also run (or reuse) its baselines (the estimator kinds registered as baselines: the
    calibrated and the gradient law)."""
    from clhbvs.report.compare import compare as do_compare
    from clhbvs.report.compare import incomplete
    from clhbvs.report.rundata import RunDirError

    run_dirs = list(run_dirs or [])
    if where:
        run_dirs += [d for d in where_runs(runs_dir, where) if d not in run_dirs]
    if not run_dirs:
        fail("give run directories, or --where KEY=VALUE to find them")
    for d in run_dirs:
        not_in_use(d)
    runs = [load_run_or_exit(d) for d in run_dirs]
    if visp and len(runs) != 1:
        fail("--visp runs baselines, which compare does for one run only")
    if len(runs) == 1:
        runs += _baselines(runs[0], run_dirs[0], visp)
    out = out or (run_dirs[0] / "compare")
    for run in runs:
        if why := incomplete(run):
            typer.echo(f"warning: {why}: its final values are not comparable", err=True)
    try:
        files, rows = do_compare(runs, out, titles)
    except RunDirError as exc:
        fail(str(exc))
    typer.echo((out / "compare.md").read_text(encoding="utf-8"))
    typer.echo(f"{len(files)} files in {out}")
