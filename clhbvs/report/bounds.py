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


def bound_table(run_dir: str, sigma_px: float = 1.0, t_e_s: float = 25.0) -> list[str]:
    """The bound at ``sigma_px`` for each data model over the learning window and the whole run,
    from a run directory's log (its true θ and the corners it logged): `python -m
    clhbvs.report.bounds RUN_DIR`."""
    path = f"{run_dir}/log.mcap"
    log, meta = read_log(path), read_metadata(path)
    tick, gt = log[topics.TICK], log[topics.GROUND_TRUTH]
    n = min(len(tick["t"]), len(gt["t"]))
    K = np.array(json.loads(meta["setup"]["K"]), float)
    D = D_from_theta(gt["theta"][n - 1], float(gt["d34"][n - 1]))
    corners = gt["corners_base"][:n].reshape(n, 4, 3)
    seen = tick["target_visible"][:n] > 0.5
    spans = {f"0–{t_e_s:g} s": seen & (tick["t"][:n] < t_e_s - 1e-9), "whole run": seen}
    lines = [f"√tr(CRLB)/‖θ‖ at {sigma_px:g} px per coordinate, {run_dir}"]
    point_sets: tuple[Literal["qe", "tag"], ...] = ("qe", "tag")
    for points in point_sets:
        models: tuple[tuple[Model, bool], ...] = (("dlt", True), ("rigid", True), ("rigid", False))
        for model, given in models:
            cells = []
            for span, used in spans.items():
                P = corners[used][:, : 1 if points == "qe" else 4].reshape(-1, 3)
                b = theta_crlb_rel(K, D, P, sigma_px, DataModel(points, "all", model, given))
                cells.append(f"{span} {100 * b:.3f} %")
            d34 = "d34 given" if given else "d34 estimated"
            lines.append(f"  {points:3s} {model:5s} {d34:13s}  " + "   ".join(cells))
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


def nuisance_table(run_dir: str, sigma_px: float = 0.2) -> list[str]:
    """θ's and d34's bound at ``sigma_px`` from the four corners of every measured tick (the
    nominal arm at the logged joint readings) with each set of nuisances unknown: without a
    prior (the Schur complement) and with the lab's stated spreads, or a kind's own priors
    (kind bundle's; metrics.bound_inputs); the
    last row every nuisance the lab has (metrics.json's), the link errors with their prior
    only."""
    import yaml

    from clhbvs.config_io import run_config
    from clhbvs.metrics import bound_inputs, logged_frames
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
    lines = [
        f"θ: √tr(CRLB)/‖θ‖, d34: its std; the four corners of {int(seen.sum())} frames at "
        f"{sigma_px:g} px, {run_dir}",
        f"  {'unknown besides the pose':56s} {'no prior':>22s}   {priors:>22s}",
    ]
    for nu in sets:
        cells = []
        for prior in (None, b.prior_std):
            if prior is None and "links" in nu:  # not all identifiable without their prior
                cells.append("—")
                continue
            th, d34 = theta_d34_bound(pose_bound(b.K, D, frames, sigma_px, nu, prior, b.dist), D)
            cells.append(f"{100 * th:7.4f} % {1e3 * d34:6.3f} mm")
        lines.append(f"  {', '.join(nu) or 'nothing':56s} {cells[0]:>22s}   {cells[1]:>22s}")
    return lines


if __name__ == "__main__":
    import sys

    print("\n".join(bound_table(sys.argv[1])))
    print("\n".join(nuisance_table(sys.argv[1], *map(float, sys.argv[2:3]))))
