"""Whole processes, as a user starts them: ``clhbvs run`` against a bare physics process doing
the same steps, ``clhbvs --help``, and the peak memory of logged runs of growing length.
Each process is timed from spawn to exit (imports, set-up, loop, logs, metrics)."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from clhbvs.physics_floor import FLOOR, STILL, commands_of

ROOT = Path(__file__).resolve().parent.parent
PAPER = str(ROOT / "configs" / "paper.yaml")
CLI = [sys.executable, "-m", "clhbvs.cli"]


def _process(argv: list[str]) -> tuple[float, int]:
    """(wall seconds, peak resident memory in bytes) of one process run to its end."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=ROOT)
    try:
        _, status, usage = os.wait4(proc.pid, 0)
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} exited {proc.returncode}: {err[-2000:]}")
    return wall, usage.ru_maxrss * 1024  # Linux reports kB


def _median_of(argv: list[str], repeats: int) -> dict:
    walls = [_process(argv)[0] for _ in range(repeats)]
    return {"wall_s_median": statistics.median(walls), "wall_s_all": walls}


def whole_process(repeats: int = 3) -> dict:
    """``clhbvs run configs/paper.yaml`` (with and without Rerun) against the physics floor
    (python -m clhbvs.physics_floor: the same physics steps replaying the run's commands, and
    with the arm at rest), alternating within each repeat; ``clhbvs --help``."""
    with tempfile.TemporaryDirectory() as tmp:
        runs = ["--runs-dir", tmp, "-q"]
        print("whole processes: the run's commands …", file=sys.stderr, flush=True)
        first = Path(tmp) / "commands"
        _process([*CLI, "run", PAPER, "--runs-dir", str(first), "-q", "--no-rerun"])
        (run_dir,) = [p for p in first.iterdir() if p.is_dir()]
        commands = Path(tmp) / "commands.npy"
        np.save(commands, commands_of(run_dir))
        floor = [sys.executable, "-m", "clhbvs.physics_floor", PAPER]
        argvs = {
            "clhbvs run configs/paper.yaml": [*CLI, "run", PAPER, *runs],
            "clhbvs run configs/paper.yaml --no-rerun": [*CLI, "run", PAPER, *runs, "--no-rerun"],
            FLOOR: [*floor, str(commands)],
            STILL: floor,
        }
        walls: dict[str, list[float]] = {k: [] for k in argvs}
        for i in range(repeats):
            print(f"whole processes, repeat {i + 1}/{repeats} …", file=sys.stderr, flush=True)
            for key, argv in argvs.items():
                walls[key].append(_process(argv)[0])
    rows = {k: {"wall_s_median": statistics.median(v), "wall_s_all": v} for k, v in walls.items()}
    median = {k: statistics.median(v) for k, v in walls.items()}
    runs_ = [k for k in walls if k.startswith("clhbvs")]
    return {
        "processes": rows,
        "ratio_to_physics_floor": {k: median[k] / median[FLOOR] for k in runs_},
        "ratio_to_still_floor": {k: median[k] / median[STILL] for k in runs_},
        "help": _median_of([*CLI, "--help"], 5),
    }


# the run's own high-water mark, read as it exits: a process forked from this (large) one
# starts with this one's resident set counted in its ru_maxrss, exec or not
_PEAK = (
    "import atexit, runpy, sys\n"
    "def peak(out=sys.argv[1]):\n"
    "    for line in open('/proc/self/status'):\n"
    "        if line.startswith('VmHWM:'):\n"
    "            open(out, 'w').write(line.split()[1])\n"
    "atexit.register(peak)\n"
    "sys.argv = ['clhbvs', *sys.argv[2:]]\n"
    "runpy.run_module('clhbvs.cli', run_name='__main__')\n"
)


def peak_memory(durations=(100.0, 400.0, 800.0)) -> dict:
    """Peak resident memory of the run's process (VmHWM; the recorder's process beside it
    is not counted) and the log sizes of logged paper runs (MCAP + Rerun) of each length."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for T in durations:
            print(f"peak memory, {T:g}-s logged run …", file=sys.stderr, flush=True)
            runs, peak = Path(tmp) / f"{T:g}", Path(tmp) / f"{T:g}.peak"
            args = ["run", PAPER, "--runs-dir", str(runs), "-q", "--set", f"duration_s={T}"]
            wall, _ = _process([sys.executable, "-c", _PEAK, str(peak), *args])
            rss = int(peak.read_text()) * 1024
            (run_dir,) = [p for p in runs.iterdir() if p.is_dir()]
            sizes = {p.name: p.stat().st_size for p in run_dir.iterdir() if p.is_file()}
            out[f"{T:g}"] = {
                "wall_s": wall,
                "peak_rss_bytes": rss,
                "log_mcap_bytes": sizes.get("log.mcap", 0),
                "recording_rrd_bytes": sizes.get("recording.rrd", 0),
            }
    return out


def print_process(result: dict, memory: dict) -> None:
    n = len(result["processes"]["clhbvs run configs/paper.yaml"]["wall_s_all"])
    print(f"\nwhole processes (spawn to exit), medians of {n}")
    for k, r in result["processes"].items():
        ratio = result["ratio_to_physics_floor"].get(k)
        tail = f"  {ratio:.2f}× the physics floor" if ratio else ""
        print(f"  {k:72s} {r['wall_s_median']:6.2f} s{tail}")
    print(f"  {'clhbvs --help':72s} {result['help']['wall_s_median']:6.2f} s")
    print("peak memory of a logged paper run's process (MCAP + Rerun)")
    for T, m in memory.items():
        print(
            f"  {T + ' s':>7s}: {m['peak_rss_bytes'] / 2**20:6.0f} MiB peak, log.mcap "
            f"{m['log_mcap_bytes'] / 2**20:5.1f} MiB, recording.rrd "
            f"{m['recording_rrd_bytes'] / 2**20:5.1f} MiB"
        )
