"""``make bench-growth``: wall time per simulated second of the closed loop (no logging) for
runs of 100, 400 and 800 s — kind ml, kind bundle and the paper's law — so a cost that grows
with the run shows as a rising row. Medians of repeated runs; the set-up is not timed."""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

from clhbvs.config_io import load_config
from clhbvs.experiment import run_experiment
from clhbvs.recording.sink import Sink
from clhbvs.setup import build_setup

ROOT = Path(__file__).resolve().parent.parent
CASES = {
    "kind ml (information.yaml)": ("information.yaml", []),
    "kind bundle (lab.yaml)": ("lab.yaml", ["estimator.kind=bundle"]),
    "the paper's law (paper.yaml)": ("paper.yaml", []),
}
DURATIONS_S = (100.0, 400.0, 800.0)


def growth_bench(repeats: int = 3, durations=DURATIONS_S) -> dict:
    """{case: {duration: {wall_s_median, wall_s_all, wall_per_sim_s}}}, and per case the
    ratio of the longest run's wall per simulated second to the shortest's. The lengths
    alternate within each repeat (100, 400, 800 s, then again): a machine whose speed drifts
    over the minutes this takes slows every length alike, not the last one measured."""
    out: dict = {}
    for name, (file, sets) in CASES.items():
        cfgs = {
            T: load_config(ROOT / "configs" / file, [*sets, f"duration_s={T}"]) for T in durations
        }
        walls: dict[float, list[float]] = {T: [] for T in durations}
        for i in range(repeats):
            for T, cfg in cfgs.items():
                print(f"{name}, {T:g} s, repeat {i + 1}/{repeats} …", file=sys.stderr, flush=True)
                setup = build_setup(cfg)
                t0 = time.perf_counter()
                run_experiment(cfg, Sink(), setup)
                walls[T].append(time.perf_counter() - t0)
        rows: dict[str, dict] = {
            f"{T:g}": {
                "wall_s_median": statistics.median(w),
                "wall_s_all": w,
                "wall_per_sim_s": statistics.median(w) / T,
            }
            for T, w in walls.items()
        }
        first, last = rows[f"{durations[0]:g}"], rows[f"{durations[-1]:g}"]
        out[name] = {"runs": rows, "growth": last["wall_per_sim_s"] / first["wall_per_sim_s"]}
    return {"repeats": repeats, "cases": out}


def print_growth(result: dict) -> None:
    durations = list(next(iter(result["cases"].values()))["runs"])
    head = "".join(f"{d + ' s':>12s}" for d in durations)
    n = result["repeats"]
    print(f"\nwall per simulated second (ms), closed loop without logging; median of {n}")
    print(f"{'':32s}{head}{'last / first':>14s}")
    for name, c in result["cases"].items():
        cells = "".join(f"{1e3 * c['runs'][d]['wall_per_sim_s']:12.1f}" for d in durations)
        print(f"{name:32s}{cells}{c['growth']:14.2f}")


def main(repeats: int = 3) -> dict:
    result = growth_bench(repeats)
    print_growth(result)
    (ROOT / "bench-growth.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {ROOT / 'bench-growth.json'}")
    return result


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 3)
