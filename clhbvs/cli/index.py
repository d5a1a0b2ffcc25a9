"""``clhbvs runs``: the run directories under a folder, filtered and sorted (report.index)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from clhbvs.cli.common import fail

WhereOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--where",
        help="KEY=VALUE (or !=, <, <=, >, >=): a config path (estimator.kind), a manifest "
        "field (status), a metric (theta_rel_error_final), kind, tag; repeat to narrow.",
    ),
]


def runs(
    runs_dir: Annotated[Path, typer.Argument(help="Where the run directories are.")] = Path("runs"),
    where: WhereOpt = None,
    sort: Annotated[
        str | None, typer.Option(help="A key to sort by (-KEY: descending); default: started.")
    ] = None,
    sweeps: Annotated[bool, typer.Option("--sweeps", help="List sweep jobs too.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="JSON, a record a run.")] = False,
) -> None:
    """List the run directories under RUNS_DIR: status, config name, kind, seed, overrides,
    key metrics and tags; filter with --where, sort with --sort."""
    from clhbvs.report.index import QueryError, find_runs, select, table
    from clhbvs.report.index import as_json as to_json

    if not runs_dir.is_dir():
        fail(f"{runs_dir}: not a directory")
    try:
        entries = select(find_runs(runs_dir, sweeps), where or [], sort)
    except QueryError as exc:
        fail(str(exc))
    if as_json:
        typer.echo(json.dumps(to_json(entries), indent=2))
        return
    typer.echo(table(entries))
    typer.echo(f"{len(entries)} run{'s' if len(entries) != 1 else ''}", err=True)


def where_runs(runs_dir: Path, where: list[str]) -> list[Path]:
    """The run directories under ``runs_dir`` that match every filter (exit 2 when none)."""
    from clhbvs.report.index import QueryError, find_runs, select

    if not runs_dir.is_dir():
        fail(f"--runs-dir {runs_dir}: not a directory")
    try:
        found = select(find_runs(runs_dir), where)
    except QueryError as exc:
        fail(str(exc))
    if not found:
        fail(f"no run under {runs_dir} matches {' and '.join(where)}")
    return [e.path for e in found]
