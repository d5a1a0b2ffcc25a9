"""``clhbvs view``: a run's Rerun recording in the native viewer or the web viewer."""

from __future__ import annotations

from typing import Annotated

import typer

from clhbvs.cli.common import RunDirArg, fail


def view(
    run_dir: RunDirArg,
    web: Annotated[
        bool,
        typer.Option(
            "--web", help="Serve Rerun's web viewer on 127.0.0.1 (for machines without a display)."
        ),
    ] = False,
    port: Annotated[
        int | None,
        typer.Option(
            min=0,
            max=65535,
            help="The server's port: --web's (default 9090, the recording on the next port), "
            "--foxglove's (default 8765); 0: free ones.",
        ),
    ] = None,
    foxglove: Annotated[
        bool,
        typer.Option(
            "--foxglove",
            help="Serve RUN_DIR/log.mcap to Foxglove over ws://127.0.0.1 (Open connection → "
            "Foxglove WebSocket), at --speed × its simulated time, until Ctrl-C.",
        ),
    ] = False,
    speed: Annotated[
        float, typer.Option(min=0.0, help="--foxglove: replay speed (0: as fast as it reads).")
    ] = 1.0,
) -> None:
    """Open RUN_DIR/recording.rrd in the Rerun viewer: the native one where there is a display,
    or (--web) the web viewer served from here, until Ctrl-C; or (--foxglove) serve its log to
    Foxglove."""
    import os
    import tempfile
    from pathlib import Path

    if foxglove:
        _foxglove(run_dir, port, speed)
        return

    from clhbvs.runner import RRD_NAME
    from clhbvs.viewer import ViewerDied, open_native

    rrd = run_dir / RRD_NAME
    if not rrd.is_file():
        fail(f"{rrd}: missing (was the run made with --no-rerun?)")
    if web:
        _web(run_dir, rrd, port)
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        fail(
            f"no display here. `clhbvs view {run_dir} --web` serves the web viewer (open it "
            f"through an SSH tunnel); or copy {rrd} to a machine with one (`rerun {rrd}`), or "
            f"open {run_dir / 'log.mcap'} in Foxglove.",
            1,
        )
    try:  # the blueprint's file stays for the viewer, which outlives this command
        open_native(rrd, blueprint=_blueprint_file(run_dir, Path(tempfile.mkdtemp("-clhbvs-view"))))
    except ViewerDied as exc:
        fail(
            f"the Rerun viewer exited at start ({exc}); `clhbvs view {run_dir} --web` works "
            "without a display",
            1,
        )
    typer.echo(f"opened {rrd} in the Rerun viewer")


def _web(run_dir, rrd, port: int | None) -> None:
    """--web: the recording and the view's blueprint served to Rerun's web viewer until Ctrl-C."""
    import tempfile
    from pathlib import Path

    from clhbvs.viewer import DEFAULT_PORT, PortTaken, ViewerDied, serve_web

    try:
        with (
            tempfile.TemporaryDirectory(prefix="clhbvs-view-") as tmp,
            serve_web(
                rrd,
                DEFAULT_PORT if port is None else (port or None),
                _blueprint_file(run_dir, Path(tmp)),
            ) as v,
        ):
            typer.echo(f"serving {rrd} to Rerun's web viewer on 127.0.0.1 (Ctrl-C stops):")
            typer.echo(f"  open {v.url}")
            typer.echo(f"  from another machine: {v.tunnel_hint()}, then open the same URL")
            code = v.proc.wait()
        fail(f"the web viewer exited (exit code {code})", 1)
    except PortTaken as exc:
        fail(f"--port {port or DEFAULT_PORT}: {exc}; choose another with --port (0: free ones)")
    except ViewerDied as exc:
        fail(f"the web viewer did not start ({exc})", 1)
    except KeyboardInterrupt:
        raise typer.Exit(130) from None


def _blueprint_file(run_dir, directory):
    """view.rbl in ``directory``: the view's blueprint with each legend off the run's data
    (recording/legend.py), or None with a warning if the run's log cannot be read (the viewer
    then uses the recording's own)."""
    from clhbvs.report.view_blueprint import view_blueprint

    path = directory / "view.rbl"
    try:
        view_blueprint(run_dir).save("clhbvs", path)
    except Exception as exc:  # a damaged or partial log: the recording's blueprint will do
        typer.echo(
            f"warning: legends left in their corners ({type(exc).__name__}: {exc})", err=True
        )
        return None
    return path


_WAITING = "foxglove: waiting for a client to subscribe; the replay starts then"


def _foxglove(run_dir, port: int | None, speed: float) -> None:
    import threading

    from clhbvs.recording.foxglove_live import DEFAULT_PORT, FoxgloveServer, FoxgloveTaken, replay
    from clhbvs.runner import LOG_NAME

    log = run_dir / LOG_NAME
    if not log.is_file():
        fail(f"{log}: missing (not a run directory?)")
    try:
        server = FoxgloveServer(DEFAULT_PORT if port is None else port)
    except FoxgloveTaken as exc:
        fail(f"--port: {exc}; choose another with --port (0: a free one)")
    try:
        typer.echo(f"foxglove: open {server.url} (Open connection → Foxglove WebSocket)", err=True)
        typer.echo(f"  from another machine: {server.tunnel_hint()}", err=True)
        try:
            n = replay(server, log, speed, waiting=lambda: typer.echo(_WAITING, err=True))
        except Exception as exc:  # a damaged log: what it held up to there was sent
            fail(f"{log}: {type(exc).__name__}: {exc} (`clhbvs salvage {run_dir}` repairs it)", 1)
        typer.echo(f"foxglove: {n} messages sent; serving until Ctrl-C", err=True)
        threading.Event().wait()
    except KeyboardInterrupt:
        raise typer.Exit(0) from None
    finally:
        server.stop()
