"""``clhbvs calibrate``: the lab's eye-to-hand calibration procedure → calibration.yaml
(setup.calibrate_lab)."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from clhbvs.cli.common import ConfigArg, SetOpt, check_out_file, fail, load


class HandEyeMethod(str, Enum):
    shah = "shah"
    li = "li"


class Solver(str, Enum):
    clhbvs = "clhbvs"
    visp = "visp"


def calibrate(
    config: ConfigArg,
    set_: SetOpt = None,
    poses: Annotated[
        int | None,
        typer.Option(
            "--poses", "-m", min=3, max=200, help="Robot poses M (default: calibration.poses)."
        ),
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="Where to write it.")] = Path(
        "calibration.yaml"
    ),
    method: Annotated[
        HandEyeMethod | None,
        typer.Option(help="OpenCV robot-world/hand-eye method (default: calibration.method)."),
    ] = None,
    solver: Annotated[
        Solver | None,
        typer.Option(
            help="clhbvs: PnP, OpenCV's hand-eye solver, our bundle adjustment; visp: ViSP 3.5's "
            "vpPose and vpHandEyeCalibration on the same images (`make visp`). Default: "
            "calibration.method."
        ),
    ] = None,
) -> None:
    """Eye-to-hand calibration in simulation: rendered images of the tag in M robot poses,
    solvePnP (IPPE_SQUARE) and OpenCV's robot-world/hand-eye solver → calibration.yaml. With
    the config's calibration settings it is the procedure of `calibration.source: procedure`
    (the same poses, images and D̂_r)."""
    import numpy as np

    from clhbvs.calibration.procedure import write_calibration
    from clhbvs.calibration.solve import opencv_method
    from clhbvs.options import ConfigError
    from clhbvs.setup import calibrate_lab

    check_out_file(out)
    if solver is Solver.visp and method is not None:
        fail("--method chooses among OpenCV's solvers: give it with --solver clhbvs, or neither")
    cfg = load(config, set_)
    n = poses or cfg.calibration.poses
    how: str | None = method.value if method else None
    if solver is Solver.visp:
        how = "visp"
    elif solver is Solver.clhbvs and how is None:  # the config's OpenCV method
        how = opencv_method(cfg.calibration.method)
    try:
        result, truth = calibrate_lab(cfg, n, how)
    except ConfigError as exc:
        fail(str(exc))
    except RuntimeError as exc:
        fail(str(exc), 1)
    if result.n_poses < n:  # the reachable, visible poses ran out before M
        typer.echo(f"warning: {result.n_poses} usable poses of the {n} asked for", err=True)
    write_calibration(out, result, cfg, truth)
    typer.echo(
        f"{result.n_poses} poses, reprojection RMS "
        f"{np.sqrt(np.mean(np.square(result.residuals_px))):.4f} px; against the "
        f"simulator's truth: rotation {truth['rotation_error_deg']:.4f}°, translation "
        f"{truth['translation_error_mm']:.2f} mm, d34 {truth['d34_error_mm']:+.2f} mm"
    )
    typer.echo(str(out))
