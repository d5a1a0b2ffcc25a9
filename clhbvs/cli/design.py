"""``clhbvs design``: the learning-window excitation of least predicted Cramér–Rao bound
(design.design_excitation), written as a config."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from clhbvs.cli.common import ConfigArg, SetOpt, check_out_file, fail, load_setup


def design(
    config: ConfigArg,
    out: Annotated[Path, typer.Option("--out", help="The config to write.")],
    set_: SetOpt = None,
    data: Annotated[
        str,
        typer.Option(
            help="Whose bound to minimise: an estimator kind's (composite: the paper's law; "
            "ml: …); 'paper' is composite."
        ),
    ] = "paper",
    span: Annotated[
        str,
        typer.Option(
            help="data: the bound of the data the kind learns from (kind ml: the whole run); "
            "window: of the learning window's [0, T_e] only."
        ),
    ] = "data",
    bound: Annotated[
        str,
        typer.Option(
            help="known: the bound of θ with K, the lens and the arm known; nuisance: θ's × "
            "d34's Bayesian bound with K, the lens, the clock, the readout and the tag's mount "
            "and size unknown (the lab's stated spreads as priors), at the config's pixel noise."
        ),
    ] = "known",
    iterations: Annotated[int, typer.Option(min=1, max=500, help="Generations.")] = 30,
    check_noise: Annotated[
        str, typer.Option(help="Pixel noise levels (px) of the closed-loop check, comma-separated.")
    ] = "0,1,2",
) -> None:
    """Design the learning-window excitation that minimises the predicted Cramér–Rao bound
    (through the calibrated D̂_r) within visibility, speed and the robot's limits; write CONFIG
    with it to --out."""
    import yaml

    from clhbvs.config_io import build_config
    from clhbvs.design import Limits, design_excitation, designed_config, kind_data
    from clhbvs.options import ConfigError

    kind, levels = _checked_options(data, check_noise, span, bound)
    check_out_file(out)
    cfg, setup = load_setup(config, set_)
    lab_bound = None
    if bound == "nuisance":
        import json

        from clhbvs.bound_metrics import bound_inputs

        lab_bound = bound_inputs({"K": json.dumps(setup.lab.K.tolist())}, cfg)
    progress = _progress(lab_bound is not None)
    lim = Limits(check_noise_px=levels)
    try:
        args = (kind_data(cfg, kind), lim, iterations, cfg.seed, progress, span, lab_bound)
        d = design_excitation(cfg, setup.lab, *args)
    except ConfigError as exc:  # the config leaves nothing to design
        fail(str(exc))
    except ValueError as exc:
        fail(str(exc), 1)
    _, text = designed_config(cfg, str(config), kind, d, lim)
    build_config(yaml.safe_load(text), str(out))  # what is written must load
    out.write_text(text, encoding="utf-8")
    header = "".join(line[2:] + "\n" for line in text.splitlines() if line.startswith("# "))
    typer.echo(header.rstrip(), err=True)
    typer.echo(str(out))


def _checked_options(data: str, check_noise: str, span: str, bound: str):
    """(the estimator kind, the check's noise levels), or exit 2 naming the bad option."""
    from clhbvs.estimators import ESTIMATORS

    kind = "composite" if data == "paper" else data
    if kind not in ESTIMATORS:
        fail(f"--data {data!r}: not an estimator kind ({', '.join(ESTIMATORS)}, or paper)")
    try:
        levels = tuple(float(x) for x in check_noise.split(","))
    except ValueError:
        fail(f"--check-noise {check_noise!r}: not a comma-separated list of numbers")
    if not all(0.0 <= x <= 100.0 for x in levels):
        fail(f"--check-noise {check_noise!r}: each level must be in [0, 100] px")
    if span not in ("data", "window"):
        fail(f"--span {span!r}: not data or window")
    if bound not in ("known", "nuisance"):
        fail(f"--bound {bound!r}: not known or nuisance")
    return kind, levels


def _progress(nuisance: bool):
    import time

    t0 = time.perf_counter()

    def progress(k: int, n: int, best) -> None:
        if k < 0:  # the result failed a check: its amplitudes shrink
            typer.echo(f"  shrinking the amplitudes by 0.85: {best}", err=True)
            return
        what = (
            f"θ bound × d34 bound {1e5 * best:.4g} % mm"
            if nuisance
            else f"predicted CRLB at 1 px {100 * best:.3g} %"
        )
        s = time.perf_counter() - t0
        left = s / max(k, 1) * (n - k)  # at most: the search may converge sooner
        typer.echo(f"  generation {k}/{n}: {what} ({s:.0f} s, ≤ {left:.0f} s left)", err=True)

    return progress
