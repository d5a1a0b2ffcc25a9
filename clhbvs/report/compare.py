"""Side-by-side comparison of runs of the same experiment: overlays and a metrics table."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from clhbvs.report.efficiency import format_rms, rms_over_runs
from clhbvs.report.figures import STYLE, mark_subtasks, plt, save_figure
from clhbvs.report.rundata import RunData, RunDirError

# config sections that must agree for two runs to be comparable (the experiment itself);
# the estimator, controller gains, calibration, noise and seed may differ
SAME_EXPERIMENT = ("duration_s", "physics_hz", "robot", "trajectory")
SAME_CAMERA = ("width_px", "height_px", "fps", "K", "position_m", "look_at_m")

TABLE_COLUMNS = [
    ("run", "run"),
    ("method", "method"),
    ("pixel_error_rms_steady", "pixel RMS, steady (px)"),
    ("pixel_error_true_rms_steady", "true pixel RMS, steady (px)"),
    ("pixel_error_true_same_instant_rms_steady", "true pixel RMS at the image's instant (px)"),
    ("pixel_error_max_steady", "pixel max, steady (px)"),
    ("rotation_error_mean_steady", "mean ‖e_ω‖ (rad)"),
    ("depth_tracking_error_max_steady_m", "max |z − z_d| (m)"),
    ("depth_estimation_error_max_steady_m", "max |ẑ − z| (m)"),
    ("theta_rel_error_final", "final ‖θ̃‖/‖θ‖"),
    ("d34_error_final_m", "final d̂34 − d34 (m)"),
    ("D_rel_error_final", "final ‖D̂ − D‖/‖D‖"),
    ("theta_error_over_bound", "‖θ̃‖/‖θ‖ ÷ CRLB (this run)"),
    ("theta_rel_error_vs_reference_final", "final ‖θ̂ − θ̂_r‖/‖θ̂_r‖"),
    ("theta_convergence_time_s", "θ convergence (< 1 %) (s)"),
    ("eps_p_mean_after_te", "mean ‖ε_p‖ after T_e"),
]


def mismatch(a: RunData, b: RunData) -> str | None:
    """Why a and b are not runs of the same experiment (None if they are)."""
    da, db = a.config.model_dump(), b.config.model_dump()
    for key in SAME_EXPERIMENT:
        if da[key] != db[key]:
            return f"{key} differs"
    for key in SAME_CAMERA:
        if da["camera"][key] != db["camera"][key]:
            return f"camera.{key} differs"
    return None


def incomplete(run: RunData) -> str | None:
    """Why a run's log does not cover its whole experiment (None if it does): its final
    values are then those of an earlier instant than the others'."""
    end, duration = float(run.t[-1]) if len(run.t) else 0.0, run.config.duration_s
    status = run.manifest.get("status", "?")
    if status != "completed" or end < duration - 1.5 / run.config.camera.fps:
        return f"{run.path.name} covers 0–{end:.1f} s of its {duration:g} s (status {status})"
    return None


def check_comparable(runs: list[RunData]) -> None:
    for r in runs[1:]:
        why = mismatch(runs[0], r)
        if why:
            raise RunDirError(
                f"{r.path} and {runs[0].path} are not runs of the same experiment ({why})"
            )


def run_metrics(run: RunData) -> dict:
    m = run.computed_metrics()
    return {"run": run.path.name, "method": run.label, **m}


def _fmt(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _efficiency_table(rows: list[dict]) -> list[str]:
    """Per method with two runs or more: the efficiency, the RMS over its runs of the error over
    the bound (≥ 1 for an unbiased estimator) with its 95 % interval."""
    methods = list(dict.fromkeys(r["method"] for r in rows))
    lines = []
    for m in methods:
        sel = [r for r in rows if r["method"] == m]
        theta = rms_over_runs([r.get("theta_error_over_bound") for r in sel])
        d34 = rms_over_runs([r.get("d34_error_over_bound") for r in sel])
        if theta or d34:
            lines.append(f"| {m} | {len(sel)} | {format_rms(theta)} | {format_rms(d34)} |")
    if not lines:
        return []
    head = "| method | runs | θ efficiency, RMS over runs [95 % CI] | d34 efficiency, the same |"
    return ["", head, "|---|---|---|---|", *lines]


def write_table(rows: list[dict], out: Path) -> list[Path]:
    md = [
        "| " + " | ".join(h.replace("|", "\\|") for _, h in TABLE_COLUMNS) + " |",
        "|" + "---|" * len(TABLE_COLUMNS),
    ]
    for r in rows:
        md.append("| " + " | ".join(_fmt(r.get(k)) for k, _ in TABLE_COLUMNS) + " |")
    md += _efficiency_table(rows)
    (out / "compare.md").write_text("\n".join(md) + "\n", encoding="utf-8")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([k for k, _ in TABLE_COLUMNS])
    for r in rows:
        w.writerow(["" if r.get(k) is None else r.get(k) for k, _ in TABLE_COLUMNS])
    (out / "compare.csv").write_text(buf.getvalue(), encoding="utf-8")
    return [out / "compare.md", out / "compare.csv"]


def running_mean(t: np.ndarray, y: np.ndarray, window_s: float = 1.0) -> np.ndarray:
    """The mean of ``y`` over the last ``window_s`` (fewer samples at the start): noisy traces
    of several runs stay readable on top of each other."""
    n = max(1, int(round(window_s / np.median(np.diff(t))))) if len(t) > 1 else 1
    c = np.concatenate([[0.0], np.cumsum(y)])
    k = np.arange(1, len(y) + 1)
    lo = np.maximum(k - n, 0)
    return (c[k] - c[lo]) / (k - lo)


def write_overlays(runs: list[RunData], out: Path, titles: bool = True) -> list[Path]:
    # (label, log scale, 1-s running mean, the series): the noisy ones are averaged
    series = [
        (
            "$\\|(e_{v1}, e_{v2})\\|$ (px)",
            False,
            True,
            lambda r: np.linalg.norm(r.tick["e_v"][:, :2], axis=1),
        ),
        (
            "$\\|e_\\omega\\|$ (rad)",
            False,
            True,
            lambda r: np.linalg.norm(r.tick["e_w"], axis=1),
        ),
        ("$\\hat z - z$ (m)", False, False, lambda r: r.tick["z_hat"] - r.truth["z"]),
        (
            "$\\|\\tilde\\theta\\| / \\|\\theta\\|$",
            True,
            False,
            lambda r: r.theta_rel_error,
        ),
        (
            "$\\|\\epsilon_p\\|$",
            True,
            True,
            lambda r: np.linalg.norm(r.tick["eps_p"], axis=1),
        ),
    ]
    written: list[Path] = []
    with plt.rc_context(STYLE):
        fig, axs = plt.subplots(len(series), 1, figsize=(7.0, 10.5), sharex=True)
        for ax, (label, log, smooth, fn) in zip(axs, series):
            for r in runs:
                y = running_mean(r.t, fn(r)) if smooth else fn(r)
                if log:
                    ax.semilogy(r.t, np.maximum(y, 1e-12), label=f"{r.label} ({r.path.name})")
                else:
                    ax.plot(r.t, y, label=f"{r.label} ({r.path.name})", alpha=0.85)
            ax.set_ylabel(label)
            mark_subtasks(ax, runs[0])
        for ax in axs[:-1]:
            ax.set_xlabel("")
        fig.legend(
            *axs[0].get_legend_handles_labels(),
            loc="outside lower center",
            fontsize=8,
            title="pixel error, ‖e_ω‖ and ‖ε_p‖ as 1-s running means",
            title_fontsize=8,
        )
        title = "comparison of runs of the same experiment"
        if titles:
            fig.suptitle(title)
        save_figure(fig, out, "compare", written, title=title)
    return written


def compare(runs: list[RunData], out: Path, titles: bool = True) -> tuple[list[Path], list[dict]]:
    check_comparable(runs)
    out.mkdir(parents=True, exist_ok=True)
    rows = [run_metrics(r) for r in runs]
    return write_table(rows, out) + write_overlays(runs, out, titles), rows
