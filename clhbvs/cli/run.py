"""``clhbvs run``: simulate a config into a run directory (runner.run_to_dir)."""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path
from typing import Annotated

import typer

from clhbvs.cli.common import ConfigArg, ProgressMode, SetOpt, fail, load_setup, progress_printer

SUMMARY_KEYS = (
    "status",
    "sim_duration_s",
    "wall_time_s",
    "real_time_factor",
    "theta_rel_error_final",
    "d34_error_final_m",
    "D_rel_error_final",
    "theta_crlb_rel",
    "theta_error_over_bound",
    "theta_convergence_time_s",
    "theta_rel_error_vs_reference_final",
    "steady_from_s",
    "pixel_error_rms_steady",
    "pixel_error_true_rms_steady",
    "pixel_error_true_same_instant_rms_steady",
    "rotation_error_mean_steady",
    "rotation_error_true_mean_steady",
    "depth_tracking_error_max_steady_m",
    "depth_estimation_error_max_steady_m",
    "base_path_error_max_steady_m",
    "psi_min_eig_frozen",
    "d34_true",
    "d34_used",
)


def summary(metrics: dict) -> str:
    lines = []
    for k in SUMMARY_KEYS:
        v = metrics.get(k)
        lines.append(f"  {k:36s} {v:.6g}" if isinstance(v, float) else f"  {k:36s} {v}")
    return "\n".join(lines)


def run(
    config: ConfigArg,
    set_: SetOpt = None,
    runs_dir: Annotated[Path, typer.Option("--runs-dir", help="Where run dirs go.")] = Path("runs"),
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress, no summary.")] = False,
    no_rerun: Annotated[bool, typer.Option("--no-rerun", help="Skip recording.rrd.")] = False,
    progress_mode: Annotated[
        ProgressMode,
        typer.Option(
            "--progress",
            help="auto (a bar on a terminal), bar, plain (a line per simulated "
            "second on stderr) or none.",
        ),
    ] = ProgressMode.auto,
    live: Annotated[
        bool,
        typer.Option(
            "--live",
            help="Stream the recording while the run goes on: Rerun's web viewer on 127.0.0.1 "
            "(the URL is printed; it serves until Ctrl-C after the run).",
        ),
    ] = False,
    live_connect: Annotated[
        str | None,
        typer.Option(
            help="Stream to a Rerun viewer or server already running, e.g. "
            "rerun+http://127.0.0.1:9876/proxy (a native `rerun`).",
        ),
    ] = None,
    live_port: Annotated[
        int | None,
        typer.Option(
            min=0,
            max=65534,
            help="--live: the web viewer's port (default 9090; the run's stream on the next "
            "port); 0: free ones.",
        ),
    ] = None,
    realtime: Annotated[
        bool, typer.Option("--realtime", help="Pace the simulation at real time (to watch it).")
    ] = False,
    foxglove: Annotated[
        bool,
        typer.Option(
            "--foxglove",
            help="Serve the run to Foxglove while it goes on (ws://127.0.0.1:8765: Open "
            "connection → Foxglove WebSocket; it serves until Ctrl-C after the run).",
        ),
    ] = False,
    foxglove_port: Annotated[
        int | None, typer.Option(min=0, max=65535, help="--foxglove: its port (0: a free one).")
    ] = None,
    tag: Annotated[
        list[str] | None,
        typer.Option("--tag", help="A label kept in manifest.json (`clhbvs runs --where tag=…`)."),
    ] = None,
) -> None:
    """Simulate CONFIG and write a run directory; its path is the last line printed."""
    _check_live_options(live, live_connect, live_port, foxglove, foxglove_port)
    cfg, setup = load_setup(config, set_)  # every check before anything is written
    with ExitStack() as stack:
        served = _serve(stack, live_port) if live else None
        if served is not None:
            live_connect = served.data_url
        fox = _serve_foxglove(stack, foxglove_port) if foxglove else None
        gone = _viewer_gone(served) if served is not None else None
        metrics, stop = _simulate(
            cfg, setup, runs_dir, config, set_ or [], quiet, no_rerun, progress_mode,
            live_connect, realtime, tag or [], fox, gone,
        )  # fmt: skip
        if not stop.requested():
            _serve_after_the_run(served, fox)
    _exit_status(metrics, stop)


def _check_live_options(live, live_connect, live_port, foxglove, foxglove_port) -> None:
    """Exit 2 on options that contradict each other or a viewer that is not there."""
    if live and live_connect:
        fail("--live serves a viewer, --live-connect streams to one: give one of them")
    if live_port is not None and not live:
        fail(f"--live-port {live_port}: the port of the viewer --live serves; give --live too")
    if foxglove_port is not None and not foxglove:
        fail(f"--foxglove-port {foxglove_port}: the port --foxglove serves on; give --foxglove too")
    if live_connect and not live_connect.startswith(
        ("rerun://", "rerun+http://", "rerun+https://")
    ):
        fail(f"--live-connect {live_connect!r}: a rerun+http://HOST:PORT/proxy URL")
    if live_connect and (why := _not_listening(live_connect)):
        fail(f"--live-connect {live_connect}: {why}; start the viewer first, or use --live")


def _viewer_gone(served):
    """() → why --live's viewer is gone ('' while it runs): its stream stops waiting then."""

    def gone() -> str:
        code = served.proc.poll()
        return "" if code is None else f"the live viewer exited (exit code {code})"

    return gone


def _serve_after_the_run(served, fox) -> None:
    """The live viewer (or Foxglove server) serves the finished run until Ctrl-C; a viewer
    that died during the run is said to have, not announced as serving."""
    if served is not None and (code := served.proc.poll()) is not None:
        typer.echo(
            f"warning: the live viewer exited during the run (exit code {code}); the run "
            "directory is complete (`clhbvs view RUN_DIR --web` shows it)",
            err=True,
        )
        served = None
    if served is None and fox is None:
        return
    import signal

    # "until Ctrl-C" holds even where SIGINT came ignored (a background job of a script, which
    # a supervisor then signals): the run itself took it (StopOnSignals), so does this wait
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:  # the message inside: a Ctrl-C right after it is still a clean end
        typer.echo("live: the run is over; serving it until Ctrl-C", err=True)
        if served is not None:
            served.proc.wait()
        else:
            _wait_for_ctrl_c()
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGINT, old)


def _wait_for_ctrl_c() -> None:
    import threading

    threading.Event().wait()  # until Ctrl-C (KeyboardInterrupt) or SIGTERM (exit 130)


def _serve_foxglove(stack: ExitStack, port: int | None):
    from clhbvs.recording.foxglove_live import DEFAULT_PORT, FoxgloveServer, FoxgloveTaken

    try:
        server = FoxgloveServer(DEFAULT_PORT if port is None else port)
    except FoxgloveTaken as exc:
        fail(f"--foxglove-port: {exc}; choose another with --foxglove-port (0: a free one)")
    stack.callback(server.stop)
    typer.echo(f"foxglove: open {server.url} (Open connection → Foxglove WebSocket)", err=True)
    typer.echo(f"  from another machine: {server.tunnel_hint()}", err=True)
    return server


def _not_listening(url: str, timeout_s: float = 5.0) -> str:
    """'' when something accepts a connection at the URL's host and port, else why not (a
    stream to nobody would wait for a viewer that never comes)."""
    import socket
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(url)
        host, port = parts.hostname, parts.port
    except ValueError as exc:
        return f"not a URL ({exc})"
    if not host or port is None:
        return "no host and port in it"
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return ""
    except OSError as exc:
        return f"nothing listens at {host}:{port} ({exc.strerror or exc})"


def _serve(stack: ExitStack, port: int | None):
    from clhbvs.viewer import DEFAULT_PORT, PortTaken, ViewerDied, serve_live

    try:
        served = stack.enter_context(serve_live(DEFAULT_PORT if port is None else (port or None)))
    except PortTaken as exc:
        taken = port or DEFAULT_PORT
        fail(f"--live-port {taken}: {exc}; choose another with --live-port (0: free ones)")
    except ViewerDied as exc:
        fail(f"the live viewer did not start ({exc})", 1)
    typer.echo(f"live: open {served.url}", err=True)
    typer.echo(f"  from another machine: {served.tunnel_hint()}", err=True)
    return served


def _simulate(
    cfg, setup, runs_dir, config, sets, quiet, no_rerun, mode, connect, realtime, tags, fox=None,
    gone=None,
):  # fmt: skip
    from clhbvs.options import ConfigError
    from clhbvs.rundir import RunsDirError
    from clhbvs.runner import DiskFull, Live, RunNotStarted, StopOnSignals, run_to_dir

    progress, bar = progress_printer(mode.value, quiet, cfg.name, cfg.duration_s)
    stream = Live(connect, realtime, fox, gone) if (connect or realtime or fox) else None
    try:
        with StopOnSignals() as stop:  # from before the run directory exists to the metrics
            run_dir, metrics = run_to_dir(
                cfg, setup, runs_dir, str(config), sets, progress, not no_rerun, stop, stream, tags
            )
    except (ConfigError, RunsDirError) as exc:
        fail(str(exc))
    except DiskFull as exc:
        fail(str(exc), 1)
    except RunNotStarted as exc:
        typer.echo(f"interrupted: {exc}", err=True)
        raise typer.Exit(130) from None
    finally:
        if bar is not None:
            bar.stop()
    if not quiet:
        typer.echo(summary(metrics))
    typer.echo(str(run_dir))
    return metrics, stop


def _exit_status(metrics: dict, stop) -> None:
    if metrics["status"] == "interrupted":
        typer.echo(f"run interrupted ({metrics.get('reason', '')}); its data is kept", err=True)
        raise typer.Exit(130)
    if stop.requested():  # after the last tick: the run is complete, the signal still counts
        typer.echo(f"{stop.requested()} after the run ended: its data is complete", err=True)
        raise typer.Exit(130)
    if metrics["status"] != "completed":
        typer.echo(f"error: run {metrics['status']}: {metrics.get('reason', '')}", err=True)
        raise typer.Exit(1)
