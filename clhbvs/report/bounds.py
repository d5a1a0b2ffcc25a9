"""The Cramér–Rao bound of a run's data for each data model, over the learning window and the
whole run, from the run's log (its true θ and the corners it logged):
``python -m clhbvs.report.bounds RUN_DIR``."""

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


if __name__ == "__main__":
    import sys

    print("\n".join(bound_table(sys.argv[1])))
