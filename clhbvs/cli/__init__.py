"""The ``clhbvs`` command line: one module per command, each parsing, validating, calling one
library function and reporting. A command imports what it runs inside its body (deliberately
lazy: ``clhbvs --help``, ``clhbvs config schema`` and ``clhbvs validate`` load neither
pybullet nor OpenCV, SciPy or matplotlib)."""

from __future__ import annotations

import inspect
import os
import signal
import sys
from typing import Annotated


def _in_a_worker() -> bool:
    """Imported by a multiprocessing child (a sweep's or plot's worker) as its copy of the main
    module: it has multiprocessing loaded already, under a name of its own."""
    mp = sys.modules.get("multiprocessing")
    return mp is not None and mp.current_process().name != "MainProcess"


if _in_a_worker():  # a spawned worker watches its parent from here, before its ≈ 1 s of imports
    from clhbvs.children import watch_parent_early

    watch_parent_early()


# the SIGTERMs this process took through ``_exit_130``: a library that turns the SystemExit into
# its own error (pydantic-core building a schema during an import: a SchemaError) must still end
# the command quietly with 130, not print that error's traceback
_TERMINATED: list[int] = []


def _exit_130(signum, frame) -> None:
    _TERMINATED.append(signum)
    raise SystemExit(130)


def _unraisable(hook):
    """A SIGTERM that lands in code whose exceptions Python swallows (an import lock's or a
    weakref's callback) would print "Exception ignored … SystemExit" and carry on: exit there."""

    def handle(info) -> None:
        if isinstance(info.exc_value, SystemExit) and info.exc_value.code == 130:
            sys.stderr.flush()
            os._exit(130)
        hook(info)

    return handle


def _exit_now(signum, frame) -> None:
    os._exit(130)


# from before the imports below (≈ 0.1 s) until a command installs its own handling (a run
# finishes its directory, a sweep stops its workers), SIGTERM exits 130 like an interrupt:
# nothing has been written yet. A worker ends at once: stopped while it starts (inside an
# import, where an exception becomes a RuntimeError and a traceback on the shared stderr)
# there is nothing of its own to finish
signal.signal(signal.SIGTERM, _exit_now if _in_a_worker() else _exit_130)
sys.unraisablehook = _unraisable(sys.unraisablehook)


import typer  # noqa: E402

from clhbvs.cli import calibrate, configs, design, index, results, run, runs, sweep, view  # noqa: E402


def _stream_of(exc: BaseException) -> str:
    """'standard output' (or error) when ``exc`` came from writing a command's output (an
    ``echo``), '' when from anything else (a file, a socket): the innermost frame decides."""
    frames = []
    tb = exc.__traceback__
    while tb is not None:
        frames.append(tb.tb_frame)
        tb = tb.tb_next
    for frame in reversed(frames):
        code = frame.f_code
        if code.co_name == "echo" and ("click" in code.co_filename or "typer" in code.co_filename):
            return "standard error" if frame.f_locals.get("err") else "standard output"
        if "clhbvs" in code.co_filename:
            return ""
    return ""


def os_error_line(exc: OSError) -> str:
    """What an OSError a command did not handle says: the file it names, standard output when
    that is what cannot be written (a full disk, a closed pipe), else the error itself (a
    connection refused, …) — never standard output for an error that is not of it."""
    why = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is not None:
        return f"error: {exc.filename}: {why}"
    if stream := _stream_of(exc):
        return f"error: cannot write to {stream}: {why}"
    return f"error: {type(exc).__name__}: {why}"


class _App(typer.Typer):
    """The command line: an OSError no command handled (stdout on a full disk or a closed
    pipe, a file it could not write) is a one-line error and exit 1, not a traceback (what was
    computed is already on disk); any error after a SIGTERM is that stop: exit 130."""

    def __call__(self, *args, **kwargs):
        if sys.stdout is None:  # started with its standard output closed (`>&-`)
            if sys.stderr is not None:
                sys.stderr.write(
                    "error: standard output is closed: clhbvs prints what it made there (a "
                    "run's directory, a table); give it one (> FILE, or > /dev/null)\n"
                )
            raise SystemExit(2)
        try:
            return super().__call__(*args, **kwargs)
        except Exception as exc:
            if _TERMINATED:  # a stop that some library wrapped in an error of its own
                raise SystemExit(130) from None
            if not isinstance(exc, OSError):
                raise
            try:
                sys.stderr.write(os_error_line(exc) + "\n")
            except OSError:
                pass
            raise SystemExit(1) from None


app = _App(
    add_completion=False,
    no_args_is_help=True,
    help="CL-HBVS experiment runner: simulate, log and measure adaptive visual servoing.",
)


def _version(value: bool) -> None:
    if value:
        from clhbvs import __version__

        typer.echo(f"clhbvs {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version."),
    ] = False,
) -> None:
    """CL-HBVS experiment runner: simulate, log and measure adaptive visual servoing."""


def _unwrapped(doc: str | None) -> str:
    """A docstring as --help shows it: its paragraphs, each one line (the terminal wraps)."""
    paras = inspect.cleandoc(doc or "").split("\n\n")
    return "\n\n".join(" ".join(p.split()) for p in paras)


# in the order of a day's work: run, look, compare, sweep; then the tools
for command in (
    run.run,
    configs.validate,
    index.runs,
    runs.plot,
    runs.compare,
    view.view,
    sweep.sweep,
    results.results,
    runs.metrics,
    runs.salvage,
    design.design,
    calibrate.calibrate,
):
    app.command(help=_unwrapped(command.__doc__))(command)
app.add_typer(configs.config_app, name="config")

__all__ = ["app", "os_error_line"]

if __name__ == "__main__":
    app()
