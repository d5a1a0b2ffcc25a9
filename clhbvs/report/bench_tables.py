"""The docs' speed tables (docs/performance.md, docs/rendered-camera.md), laid out from the
bench.json `make bench` writes (kept as docs/results/bench.json: `clhbvs results --bench
bench.json` takes a new one in). Each target is judged from the number it is set on."""

from __future__ import annotations

from collections.abc import Callable

from clhbvs.report.table_kinds import StudyTable

_MIB = 2.0**20


def _target(value: float, limit: float, at_least: bool = False, text: str = "") -> str:
    """'≤ limit' (or '≥ limit') and whether ``value`` meets it."""
    met = value >= limit if at_least else value <= limit
    goal = text or f"{'≥' if at_least else '≤'} {limit:g}"
    return goal if met else f"{goal}: **not met**"


def _runs(b: dict) -> list[str]:
    r = b["results"]
    rtf = lambda k: r[k]["real_time_factor"]  # noqa: E731
    rows = [
        (f"physics alone (pybullet + computed torque, {b['physics_us_per_step']:.1f} µs a step; "
         "`python -m clhbvs.physics_floor`)", "physics only", ""),
        ("closed loop, no logging", "closed loop, no logging", ""),
        ("closed loop + MCAP", "closed loop + MCAP", ""),
        ("closed loop + MCAP + Rerun", "closed loop + MCAP + Rerun", ""),
        ("`clhbvs run` (set-up checks, loop, both logs, metrics)",
         "clhbvs run (set-up, loop, logs, metrics)", "≥ 10×, stretch 20×"),
        ("rendered camera, no logging", "rendered camera, no logging", ""),
        ("`clhbvs run`, rendered camera", "rendered camera: clhbvs run", "≥ 3×"),
        ("`clhbvs run configs/lab.yaml` (every lab effect; its procedure calibration cached)",
         "lab.yaml (every lab effect): clhbvs run", "≥ 2×"),
    ]  # fmt: skip
    lines = ["| | wall | × real time |", "|---|---|---|"]
    for label, key, goal in rows:
        x = f"{rtf(key):.1f}"
        if goal:
            limit = float(goal.split("≥ ")[1].split("×")[0])
            x = f"**{x}** (target {_target(rtf(key), limit, True, goal)})"
        lines.append(f"| {label} | {r[key]['wall_s_median']:.2f} s | {x} |")
    lines.append(
        "| `clhbvs plot` (decode the log, every figure at print size, PNG at 300 dpi, 2 "
        f"processes) | {b['plot_wall_s_median']:.2f} s | |"
    )
    return lines


def _costs(b: dict) -> list[str]:
    lo, tk, sw, v = b["logging_overhead_fraction"], b["tick"], b["sweep"], b["vision"]
    mcap, both = 100 * lo["closed loop + MCAP"], 100 * lo["closed loop + MCAP + Rerun"]
    live = 100 * b["live_overhead_fraction"]
    tick = tk["controller_plus_estimator_us"]
    w1, w2 = sw["workers_1"]["wall_s"], sw["workers_2"]["wall_s"]
    rows = [
        ("logging overhead (time inside the writers / rest of the same run): MCAP",
         f"{mcap:.1f} %", _target(mcap, 6, text="≤ 6 %")),
        ("logging overhead: MCAP + Rerun (the recorder's own process waited for)",
         f"{both:.1f} %", _target(both, 10, text="≤ 10 %")),
        ("`--live` with no viewer connected (wall time over the logged run)", f"+{live:.1f} %",
         _target(live, 15, text="≤ 15 %")),
        ("control tick, pybullet excluded: controller (image → errors → (25))",
         f"{tk['controller_us']:.0f} µs", ""),
        ("control tick: estimator ((27), (28), (11), one step of (34), window live)",
         f"{tk['estimator_us']:.0f} µs", ""),
        ("control tick: controller + estimator", f"**{tick:.0f} µs**",
         _target(tick, 200, text="≤ 200 µs")),
        (f"sweep of {sw['jobs']} × {sw['job_sim_s']:g} s jobs: 1 worker (in-process) / 2 "
         "workers (spawned)", f"{w1:.1f} s / {w2:.1f} s", ""),
        (f"sweep speed-up, 2 workers (worker start-up included; median of {sw['repeats']} "
         "repeats)", f"**{sw['speedup_2_vs_1']:.2f}×**",
         _target(sw["speedup_2_vs_1"], 1.8, True, "≥ 1.8×")),
        ("rendered frame: synthesis + noise + detection", f"{v['frame_ms_median']:.2f} ms",
         _target(v["frame_ms_median"], 5, text="≤ 5 ms")),
    ]  # fmt: skip
    return ["| | measured | target |", "|---|---|---|"] + [
        f"| {a} | {m} | {t} |" for a, m, t in rows
    ]


def _process(b: dict) -> list[str]:
    from clhbvs.physics_floor import FLOOR, STILL  # pybullet: only for these tables

    w = b["whole_process"]
    p, ratio, still = w["processes"], w["ratio_to_physics_floor"], w["ratio_to_still_floor"]
    run, bare = "clhbvs run configs/paper.yaml", "clhbvs run configs/paper.yaml --no-rerun"
    help_s = w["help"]["wall_s_median"]
    return [
        "| | wall | ratio to the physics floor (at rest) | target |",
        "|---|---|---|---|",
        f"| `{run}` | {p[run]['wall_s_median']:.2f} s | **{ratio[run]:.2f}×** "
        f"({still[run]:.2f}×) | {_target(ratio[run], 2.0, text='≤ 2.0×')} |",
        f"| `{bare}` | {p[bare]['wall_s_median']:.2f} s | {ratio[bare]:.2f}× "
        f"({still[bare]:.2f}×) | |",
        "| physics floor: `python -m clhbvs.physics_floor configs/paper.yaml COMMANDS.npy` (the "
        f"run's own physics steps, replaying its logged q̇_c; nothing else) | "
        f"{p[FLOOR]['wall_s_median']:.2f} s | 1 | |",
        "| … the arm at rest: `python -m clhbvs.physics_floor configs/paper.yaml` (as many "
        f"steps, q̇_c = 0) | {p[STILL]['wall_s_median']:.2f} s | | |",
        f"| `clhbvs --help` | {help_s:.2f} s | | {_target(help_s, 0.3, text='≤ 0.3 s')} |",
    ]


def _memory(b: dict) -> list[str]:
    m = b["peak_memory"]
    Ts = list(m)
    return [
        "| a logged paper run (MCAP + Rerun) | " + " | ".join(f"{T} s" for T in Ts) + " |",
        "|---|" + "---|" * len(Ts),
        "| peak resident memory of the run's process (its VmHWM; the recorder's process apart) | "
        + " | ".join(f"{m[T]['peak_rss_bytes'] / _MIB:.0f} MiB" for T in Ts)
        + " |",
        "| `log.mcap` / `recording.rrd` | "
        + " | ".join(
            f"{m[T]['log_mcap_bytes'] / _MIB:.1f} / {m[T]['recording_rrd_bytes'] / _MIB:.1f} MiB"
            for T in Ts
        )
        + " |",
    ] + _memory_growth(m[Ts[0]], m[Ts[-1]], f"{Ts[0]} → {Ts[-1]} s", len(Ts))


def _memory_growth(first: dict, last: dict, span: str, n: int) -> list[str]:
    """The row saying whether the peak grew no faster than the log over ``span``."""
    grew = (last["peak_rss_bytes"] - first["peak_rss_bytes"]) / _MIB
    log = (last["log_mcap_bytes"] - first["log_mcap_bytes"]) / _MIB
    met = "grows no faster than the log" if grew <= log else "**faster than the log**"
    return [
        f"| growth {span}: peak memory / `log.mcap` | {grew:.1f} / {log:.1f} MiB: {met} |"
        + " |" * (n - 1)
    ]


_GROWTH = {  # bench_growth.CASES' names → the docs' labels and targets
    "kind ml (information.yaml)": ("kind ml (`information.yaml`)", 1.15),
    "kind bundle (lab.yaml)": ("kind bundle (`lab.yaml`)", 1.15),
    "the paper's law (paper.yaml)": ("the paper's law (`paper.yaml`)", None),
}


def _growth(b: dict) -> list[str]:
    cases = b["growth"]["cases"]
    Ts = list(next(iter(cases.values()))["runs"])
    lines = [
        "| | " + " | ".join(f"{T} s" for T in Ts) + f" | {Ts[-1]} s / {Ts[0]} s | target |",
        "|---|" + "---|" * (len(Ts) + 2),
    ]
    for name, c in cases.items():
        label, limit = _GROWTH.get(name, (name, None))
        cells = " | ".join(f"{1e3 * c['runs'][T]['wall_per_sim_s']:.1f} ms" for T in Ts)
        g = c["growth"]
        goal = "" if limit is None else _target(g, limit)
        ratio = f"**{g:.2f}**" if limit is not None else f"{g:.2f}"
        lines.append(f"| {label} | {cells} | {ratio} | {goal} |")
    ml, law = cases.get("kind ml (information.yaml)"), cases.get("the paper's law (paper.yaml)")
    if ml and law:  # what learning costs at the longest run, over the paper's law
        r = ml["runs"][Ts[-1]]["wall_per_sim_s"] / law["runs"][Ts[-1]]["wall_per_sim_s"]
        lines.append(
            f"| kind ml over the paper's law, at {Ts[-1]} s |" + " |" * len(Ts)
            + f" **{r:.2f}** | {_target(r, 1.5)} |"
        )  # fmt: skip
    return lines


def _rendered(b: dict) -> list[str]:
    v, r = b["vision"], b["results"]
    rtf = r["rendered camera: clhbvs run"]["real_time_factor"]
    return [
        "| | value |",
        "|---|---|",
        f"| corner RMS, detected − true, noise-free | {v['corner_rms_px_noise_free']:.3f} px |",
        f"| corner RMS, default sensor noise ({v['default_noise_std_gray']:g} grey levels) | "
        f"{v['corner_rms_px_default_noise']:.3f} px |",
        f"| frame synthesis + noise + detection (tracked tag, median) | "
        f"{v['frame_ms_median']:.1f} ms |",
        f"| rendered paper run (`clhbvs run`: {b['sim_duration_s']:g} s, MCAP with images, "
        f"Rerun) | {rtf:.1f}× real time |",
    ]


def _writers(b: dict) -> list[str]:
    w = b["writers"]
    lines = [
        f"| writer (medians of {w['repeats']} writes) | wall | CPU | `log.mcap` | chunks | the "
        "same bytes twice | every message read back | after a SIGKILL at chunk "
        f"{w['chunks_written_before_the_kill']} |",
        "|---|---|---|---|---|---|---|---|",
    ]
    yes = {True: "yes", False: "**no**"}
    for name, r in w["writers"].items():
        kill = r["killed_after_half"]
        kept = f"{kill['messages']} of {w['messages_before_the_kill']} messages"
        lines.append(
            f"| {name} | {1e3 * r['wall_s_median']:.1f} ms | {1e3 * r['cpu_s_median']:.1f} ms | "
            f"{r['bytes'] / _MIB:.2f} MiB | {r['chunks']} | {yes[r['same_bytes_twice']]} | "
            f"{yes[r['reads_back_every_message']]} | {kept} |"
        )
    return lines


def _note(data: dict) -> str:
    m = data["machine"]
    return (
        f"*`make bench` measured it ({m['processor']}, {m['cpus']} CPUs; medians of "
        f"{data['repeats']}), kept as docs/results/bench.json; `clhbvs results --bench "
        "bench.json` takes a new one in and rewrites the tables.*"
    )


_LAYOUTS: dict[str, Callable[[dict], list[str]]] = {
    "bench-runs": _runs,
    "bench-costs": _costs,
    "bench-process": _process,
    "bench-memory": _memory,
    "bench-growth": _growth,
    "bench-rendered": _rendered,
    "bench-writers": _writers,
}
BENCH_TABLES = tuple(
    StudyTable(name, "bench", "make bench", layout, _note) for name, layout in _LAYOUTS.items()
)
