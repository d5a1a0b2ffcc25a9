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
        typer.Option(min=1, max=65535, help="The web viewer's port (default: a free one)."),
    ] = None,
) -> None:
    """Open RUN_DIR/recording.rrd in the Rerun viewer: the native one where there is a display,
    or (--web) the web viewer served from here, until Ctrl-C."""
    import os

    from clhbvs.runner import RRD_NAME
    from clhbvs.viewer import PortTaken, ViewerDied, open_native, serve_web

    rrd = run_dir / RRD_NAME
    if not rrd.is_file():
        fail(f"{rrd}: missing (was the run made with --no-rerun?)")
    if web:
        try:
            with serve_web(rrd, port) as v:
                typer.echo(f"serving {rrd} to Rerun's web viewer on 127.0.0.1 (Ctrl-C stops):")
                typer.echo(f"  open {v.url}")
                typer.echo(f"  from another machine: {v.tunnel_hint()}, then open the same URL")
                code = v.proc.wait()
            fail(f"the web viewer exited (exit code {code})", 1)
        except PortTaken as exc:
            fail(f"--port {port}: {exc}; choose another, or leave --port out for a free one")
        except ViewerDied as exc:
            fail(f"the web viewer did not start ({exc})", 1)
        except KeyboardInterrupt:
            raise typer.Exit(130) from None
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        fail(
            f"no display here. `clhbvs view {run_dir} --web` serves the web viewer (open it "
            f"through an SSH tunnel); or copy {rrd} to a machine with one (`rerun {rrd}`), or "
            f"open {run_dir / 'log.mcap'} in Foxglove.",
            1,
        )
    try:
        open_native(rrd)
    except ViewerDied as exc:
        fail(
            f"the Rerun viewer exited at start ({exc}); `clhbvs view {run_dir} --web` works "
            "without a display",
            1,
        )
    typer.echo(f"opened {rrd} in the Rerun viewer")
