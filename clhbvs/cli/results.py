"""``clhbvs results``: the docs' results tables rewritten from the sweeps that measure them
(report.results)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from clhbvs.cli.common import fail


def results(
    sweeps_dir: Annotated[
        Path | None,
        typer.Option(
            "--sweeps-dir",
            help="Take each table's numbers from DIR/<sweep name>/sweep.csv (a finished "
            "`clhbvs sweep`) into docs/results/ first.",
        ),
    ] = None,
    runs: Annotated[
        bool,
        typer.Option(
            "--runs",
            help="Rerun the runs and calibrations the run tables read (two runs, 12 calibrations; "
            "≈ 1 min) into docs/results/ first.",
        ),
    ] = False,
    studies: Annotated[
        bool,
        typer.Option(
            "--studies",
            help="Rerun the ViSP studies the study tables read (python -m "
            "clhbvs.report.visp_study …; ≈ 5 min, needs `make visp`, skipped without it) into "
            "docs/results/ first.",
        ),
    ] = False,
    bench: Annotated[
        Path | None,
        typer.Option(
            "--bench",
            help="Take FILE (the bench.json `make bench` writes) into docs/results/ first: the "
            "speed tables of docs/performance.md and docs/rendered-camera.md.",
        ),
    ] = None,
    check: Annotated[
        bool, typer.Option("--check", help="Write nothing; exit 1 naming the tables that differ.")
    ] = False,
    list_sweeps: Annotated[
        bool,
        typer.Option(
            "--list",
            help="Print the sweep files the tables need, one a line (those of an optional "
            "backend that is not installed are named on stderr instead).",
        ),
    ] = False,
) -> None:
    """Regenerate every results table of README.md and docs/ from docs/results/*.csv."""
    from clhbvs.report.results import TABLES, rewrite, sweep_tables

    root = Path.cwd()
    if list_sweeps:
        from clhbvs.visp import available

        for sweep, needs in dict.fromkeys((t.sweep, t.needs) for t in sweep_tables()):
            if needs == "visp" and not available():
                typer.echo(f"skipped {sweep}: it needs the ViSP backend (make visp)", err=True)
            else:
                typer.echo(sweep)
        return
    if not (root / "docs" / "results").is_dir():
        fail(f"{root}: no docs/results/ here; run clhbvs results in the repository's root")
    _refresh(root, sweeps_dir, runs, studies)
    if bench is not None:
        from clhbvs.report.results import take_bench

        try:
            typer.echo(f"{take_bench(root, bench)}: refreshed", err=True)
        except ValueError as exc:
            fail(str(exc))
    try:
        differ = rewrite(root, check=check)
    except ValueError as exc:
        fail(str(exc))
    if check and differ:
        typer.echo(f"out of date: {', '.join(differ)} (run clhbvs results)", err=True)
        raise typer.Exit(1)
    verb = "differ" if check else "rewritten"
    typer.echo(f"{len(TABLES)} tables, {len(differ)} {verb}")


def _refresh(root: Path, sweeps_dir: Path | None, runs: bool, studies: bool) -> None:
    """docs/results/ from finished sweeps, reruns of the run tables, and the ViSP studies."""
    from clhbvs.report.results import refresh, refresh_runs, refresh_studies

    if sweeps_dir is not None:
        if not sweeps_dir.is_dir():
            fail(f"--sweeps-dir {sweeps_dir}: not a directory")
        for path in refresh(sweeps_dir, root):
            typer.echo(f"{path}: refreshed", err=True)
        _echo_wall(sweeps_dir, root)
    if runs:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="clhbvs-results-") as work:
            for path in refresh_runs(root, Path(work)):
                typer.echo(f"{path}: refreshed", err=True)
    if studies:
        from clhbvs.visp import available

        if not available():
            typer.echo("skipped the ViSP studies: they need the ViSP backend (make visp)", err=True)
        else:
            for path in refresh_studies(root):
                typer.echo(f"{path}: refreshed", err=True)


def _echo_wall(sweeps_dir: Path, root: Path) -> None:
    """How long the tables' sweeps took, every invocation of each added up; the finished and
    wholly timed ones into docs/results/sweep-costs.json (report.sweep_costs)."""
    from clhbvs.report import sweep_costs
    from clhbvs.report.results import RESULTS_DIR, read_rows, sweep_name, sweep_tables
    from clhbvs.sweep import read_walls

    total, runs = 0.0, 0
    timed: list[str] = []
    untimed: list[str] = []
    entries: dict[str, dict] = {}
    for table in {t.sweep: t for t in sweep_tables()}.values():
        name = sweep_name(table, root)
        walls = read_walls(sweeps_dir / name)  # every invocation, resumes included
        (timed if walls else untimed).append(name)
        total += sum(float(e["wall_s"]) for e in walls)
        runs += len(walls)
        summary = sweeps_dir / name / "sweep.csv"
        rows = len(read_rows(summary)) if summary.is_file() else 0
        entries[name] = sweep_costs.entry(table.sweep, rows, walls if rows else [])
    line = (
        f"{sweeps_dir}: the tables' sweeps took {sweep_costs.hms(total)} of wall time "
        f"({len(timed)} sweeps, {runs} invocations, from their wall.json)"
    )
    if untimed:
        line += f"; not timed (no wall.json): {', '.join(untimed)}"
    typer.echo(line)
    path = root / RESULTS_DIR / f"{sweep_costs.STUDY}.json"
    old = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    if sweep_costs.write(path, sweep_costs.merged(old, entries, list(entries))):
        typer.echo(f"{path}: refreshed", err=True)
