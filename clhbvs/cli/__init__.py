"""The ``clhbvs`` command line: one module per command, each parsing, validating, calling one
library function and reporting. A command imports what it runs inside its body (deliberately
lazy: ``clhbvs --help``, ``clhbvs config schema`` and ``clhbvs validate`` load neither
pybullet nor OpenCV, SciPy or matplotlib)."""

from __future__ import annotations

import signal
import sys

import typer

from clhbvs.cli import calibrate, configs, design, run, runs, sweep, view


def _exit_130(signum, frame) -> None:
    raise SystemExit(130)


def _unraisable(hook):
    """A SIGTERM that lands in code whose exceptions Python swallows (an import lock's or a
    weakref's callback) would print "Exception ignored … SystemExit" and carry on: exit there."""

    def handle(info) -> None:
        if isinstance(info.exc_value, SystemExit) and info.exc_value.code == 130:
            import os

            sys.stderr.flush()
            os._exit(130)
        hook(info)

    return handle


# until a command installs its own handling (a run finishes its directory, a sweep stops its
# workers), SIGTERM exits 130 like an interrupt: nothing has been written yet
signal.signal(signal.SIGTERM, _exit_130)
sys.unraisablehook = _unraisable(sys.unraisablehook)


class _App(typer.Typer):
    """The command line: an output it cannot write (stdout on a full disk or a closed pipe) is a
    one-line error and exit 1, not a traceback (what was computed is already on disk)."""

    def __call__(self, *args, **kwargs):
        try:
            return super().__call__(*args, **kwargs)
        except OSError as exc:
            where = exc.filename or "standard output"
            try:
                sys.stderr.write(f"error: cannot write to {where}: {exc.strerror or exc}\n")
            except OSError:
                pass
            raise SystemExit(1) from None


app = _App(
    add_completion=False,
    no_args_is_help=True,
    help="CL-HBVS experiment runner: simulate, log and measure adaptive visual servoing.",
)
app.command()(run.run)
app.add_typer(configs.config_app, name="config")
app.command()(configs.validate)
app.command()(runs.metrics)
app.command()(calibrate.calibrate)
app.command()(design.design)
app.command()(view.view)
app.command()(sweep.sweep)
app.command()(runs.salvage)
app.command()(runs.plot)
app.command()(runs.compare)

__all__ = ["app"]

if __name__ == "__main__":
    app()
