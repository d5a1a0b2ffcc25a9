"""What the commands share: the error exit, config loading with its warnings, the options used
by several commands. Imports nothing heavy (``clhbvs --help`` loads only typer)."""

from __future__ import annotations

import sys
from contextlib import contextmanager
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, NoReturn

import typer

if TYPE_CHECKING:
    from clhbvs.config import ExperimentConfig
    from clhbvs.report.rundata import RunData

SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", help="Override a config field: dotted.path=value (value is YAML)."),
]
ConfigArg = Annotated[Path, typer.Argument(help="Experiment config (YAML).")]
RunDirArg = Annotated[Path, typer.Argument(help="A run directory.")]


class ProgressMode(str, Enum):
    auto = "auto"
    bar = "bar"
    plain = "plain"
    none = "none"


def fail(msg: str, code: int = 2) -> NoReturn:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(code)


def load(config: Path, overrides: list[str] | None) -> ExperimentConfig:
    """The config (exit 2 naming the problem); deprecated spellings warn, one line each."""
    import warnings

    from clhbvs.config_io import load_config
    from clhbvs.options import ConfigError

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", FutureWarning)
            cfg = load_config(config, overrides or [])
    except ConfigError as exc:
        fail(str(exc))
    for w in caught:
        typer.echo(f"warning: {config}: {w.message}", err=True)
    return cfg


def load_setup(config: Path, overrides: list[str] | None):
    """(config, setup.build_setup of it): every check of a run (exit 2 naming the problem)."""
    from clhbvs.options import ConfigError
    from clhbvs.setup import build_setup

    cfg = load(config, overrides)
    try:
        return cfg, build_setup(cfg)
    except ConfigError as exc:
        fail(str(exc))


def check_out_file(out: Path) -> None:
    """Before any work: --out is a file in an existing folder this process can write in (a
    probe file made and removed), so minutes of work are not lost to a place it cannot write."""
    import os
    import tempfile

    if out.is_dir() or not out.parent.is_dir():
        fail(f"--out {out}: {'is a directory' if out.is_dir() else 'its folder does not exist'}")
    try:
        fd, probe = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.probe")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        fail(f"--out {out}: cannot write in {out.parent} ({exc.strerror})")


@contextmanager
def owned(run_dir: Path, what: str):
    """The run directory owned while a command writes into it (exit 2 when another process
    owns it: a run still going, another salvage, metrics or plot)."""
    from clhbvs.ownership import RunInUse, own_run

    if not run_dir.is_dir():
        fail(f"{run_dir}: no such run directory")
    try:
        with own_run(run_dir, what):
            yield
    except RunInUse as exc:
        fail(str(exc))


def not_in_use(run_dir: Path) -> None:
    """Exit 2 when a process owns ``run_dir`` (a run still going: its log is not complete)."""
    from clhbvs.ownership import owner

    if run_dir.is_dir() and (who := owner(run_dir)):
        fail(f"{run_dir}: in use by {who}; its log is not complete until that has ended")


def load_run_or_exit(path: Path) -> RunData:
    from clhbvs.report.rundata import RunDirError, load_run

    try:
        return load_run(path)
    except RunDirError as exc:
        fail(str(exc))


def progress_printer(mode: str, quiet: bool, name: str, total: float):
    """(progress callback or None, a rich bar to stop or None) for a run of ``total`` s."""
    if mode == "plain":

        def plain(t: float) -> None:
            print(f"sim t = {t:.3f} s", file=sys.stderr, flush=True)

        return plain, None
    if quiet or mode == "none" or not (mode == "bar" or sys.stderr.isatty()):
        return None, None
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    bar = Progress(
        TextColumn(f"[bold]{name}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} s sim"),
        TimeRemainingColumn(),
        transient=True,
    )
    task = bar.add_task("run", total=total)
    bar.start()
    return (lambda t: bar.update(task, completed=t)), bar
