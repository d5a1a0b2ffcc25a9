"""The Cramér–Rao bound of a run's data for each data model, over the learning window and the
whole run, from the run's log (its true θ and the corners it logged), and the bound of θ and d34
with each set of nuisances unknown: ``python -m clhbvs.report.bounds RUN_DIR [SIGMA_PX]``."""

from __future__ import annotations

import json
from typing import Literal

import numpy as np

from clhbvs.camera import D_from_theta
from clhbvs.information import DataModel, Model, theta_crlb_rel
from clhbvs.recording import topics
from clhbvs.recording.mcap_log import read_log, read_metadata

Cell = tuple[str, str, float | None]  # (row, column, value): a bound, or None where none is


def bound_cells(run_dir: str, sigma_px: float = 1.0, t_e_s: float = 25.0) -> list[Cell]:
    """√tr(CRLB)/‖θ‖ at ``sigma_px`` for each data model (rows "qe dlt given", …, "tag rigid
    estimated") over the learning window and the whole run (columns "window", "whole"), from a
    run directory's log (its true θ and the corners it logged)."""
    path = f"{run_dir}/log.mcap"
    log, meta = read_log(path), read_metadata(path)
    tick, gt = log[topics.TICK], log[topics.GROUND_TRUTH]
    n = min(len(tick["t"]), len(gt["t"]))
    K = np.array(json.loads(meta["setup"]["K"]), float)
    D = D_from_theta(gt["theta"][n - 1], float(gt["d34"][n - 1]))
    corners = gt["corners_base"][:n].reshape(n, 4, 3)
    seen = tick["target_visible"][:n] > 0.5
    spans = {"window": seen & (tick["t"][:n] < t_e_s - 1e-9), "whole": seen}
    cells: list[Cell] = []
    point_sets: tuple[Literal["qe", "tag"], ...] = ("qe", "tag")
    for points in point_sets:
        models: tuple[tuple[Model, bool], ...] = (("dlt", True), ("rigid", True), ("rigid", False))
        for model, given in models:
            row = f"{points} {model} {'given' if given else 'estimated'}"
            for span, used in spans.items():
                P = corners[used][:, : 1 if points == "qe" else 4].reshape(-1, 3)
                b = theta_crlb_rel(K, D, P, sigma_px, DataModel(points, "all", model, given))
                cells.append((row, span, b))
    return cells


def bound_table(run_dir: str, sigma_px: float = 1.0, t_e_s: float = 25.0) -> list[str]:
    """bound_cells as `python -m clhbvs.report.bounds RUN_DIR` prints them."""
    lines = [f"√tr(CRLB)/‖θ‖ at {sigma_px:g} px per coordinate, {run_dir}"]
    cells = bound_cells(run_dir, sigma_px, t_e_s)
    spans = {"window": f"0–{t_e_s:g} s", "whole": "whole run"}
    for row in dict.fromkeys(r for r, _, _ in cells):
        points, model, given = row.split()
        text = [f"{spans[c]} {100 * v:.3f} %" for r, c, v in cells if r == row and v is not None]
        lines.append(f"  {points:3s} {model:5s} {'d34 ' + given:13s}  " + "   ".join(text))
    return lines


LAB_SPREADS = "the lab's spreads"
KIND_PRIORS = "the kind's priors"  # a kind with priors of its own (kind bundle's bundle_prior_*)
NUISANCE_SETS: tuple[tuple[str, ...], ...] = (
    (),
    ("joints",),
    ("intrinsics",),
    ("intrinsics", "joints"),
    ("intrinsics", "distortion", "joints"),
    ("intrinsics", "distortion", "joints", "clock"),
    ("mount", "tag_size"),
    ("links",),  # with their prior only
    ("intrinsics", "distortion", "joints", "clock", "mount", "tag_size"),
)


def nuisance_cells(run_dir: str, sigma_px: float = 0.2) -> tuple[list[Cell], str, int]:
    """θ's bound (√tr(CRLB)/‖θ‖) and d34's (its std, m) at ``sigma_px`` from the four corners of
    every measured tick (the nominal arm at the logged joint readings) with each set of
    nuisances unknown (rows: the set, ", "-joined, or "nothing"): without a prior (columns
    "theta", "d34": the Schur complement) and with the lab's stated spreads, or a kind's own
    priors (kind bundle's; bound_metrics.bound_inputs; "theta prior", "d34 prior"); the last
    row every nuisance the lab has (metrics.json's), the link errors with their prior only.
    Returns (cells, what the prior is, the frames seen)."""
    import yaml

    from clhbvs.bound_metrics import bound_inputs, logged_frames
    from clhbvs.config_io import run_config
    from clhbvs.nuisance import pose_bound, theta_d34_bound

    path = f"{run_dir}/log.mcap"
    log, meta = read_log(path), read_metadata(path)
    tick, gt = log[topics.TICK], log[topics.GROUND_TRUTH]
    n = min(len(tick["t"]), len(gt["t"]))
    cfg = run_config(yaml.safe_load(meta["config"]["yaml"]), path)
    b = bound_inputs(meta["setup"], cfg)
    assert b is not None
    priors = KIND_PRIORS if hasattr(cfg.estimator, "nuisance_prior") else LAB_SPREADS
    seen = tick["target_visible"][:n] > 0.5
    frames = logged_frames(tick, gt, seen, b)
    D = D_from_theta(gt["theta"][n - 1], float(gt["d34"][n - 1]))
    sets = list(NUISANCE_SETS)
    if b.nuisances != sets[-1]:  # and the clock's drift, the readout, the links it has
        sets.append(b.nuisances)
    cells: list[Cell] = []
    for nu in sets:
        row = ", ".join(nu) or "nothing"
        for suffix, prior in (("", None), (" prior", b.prior_std)):
            if prior is None and "links" in nu:  # not all identifiable without their prior
                th = d34 = None
            else:
                bound = pose_bound(b.K, D, frames, sigma_px, nu, prior, b.dist)
                th, d34 = theta_d34_bound(bound, D)
            cells += [(row, "theta" + suffix, th), (row, "d34" + suffix, d34)]
    return cells, priors, int(seen.sum())


def nuisance_table(run_dir: str, sigma_px: float = 0.2) -> list[str]:
    """nuisance_cells as `python -m clhbvs.report.bounds RUN_DIR SIGMA_PX` prints them."""
    cells, priors, frames = nuisance_cells(run_dir, sigma_px)
    value = {(r, c): v for r, c, v in cells}
    lines = [
        f"θ: √tr(CRLB)/‖θ‖, d34: its std; the four corners of {frames} frames at "
        f"{sigma_px:g} px, {run_dir}",
        f"  {'unknown besides the pose':56s} {'no prior':>22s}   {priors:>22s}",
    ]
    for row in dict.fromkeys(r for r, _, _ in cells):
        text = []
        for suffix in ("", " prior"):
            th, d34 = value[row, "theta" + suffix], value[row, "d34" + suffix]
            text.append(
                "—" if th is None or d34 is None else f"{100 * th:7.4f} % {1e3 * d34:6.3f} mm"
            )
        lines.append(f"  {row:56s} {text[0]:>22s}   {text[1]:>22s}")
    return lines


if __name__ == "__main__":
    import sys

    print("\n".join(bound_table(sys.argv[1])))
    print("\n".join(nuisance_table(sys.argv[1], *map(float, sys.argv[2:3]))))
