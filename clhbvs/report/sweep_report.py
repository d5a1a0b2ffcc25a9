"""Aggregates of a sweep: sweep.csv, a per-axis summary, and plots. Reads job directories only."""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path

import numpy as np

from clhbvs.recording import topics
from clhbvs.recording.mcap_log import read_log
from clhbvs.report.efficiency import format_rms, rms_over_runs
from clhbvs.rundir import atomic_write_json

SUCCESS_REL_ERROR = 0.01  # a job succeeds when ‖θ̃‖/‖θ‖ < 1 % at the end
# tracking metrics summarised per group as median [IQR] (name in metrics.json → column title)
TRACKING = {
    "d34_error_final_m": "final d̂34 − d34 (mm)",
    "D_rel_error_final": "final ‖D̂ − D‖/‖D‖, d34 included (%)",
    "theta_crlb_rel": "CRLB √tr/‖θ‖ (%)",
    "theta_error_over_bound": "one run's ‖θ̃‖/‖θ‖ ÷ CRLB",
    "theta_crlb_rel_nuisance_prior": "CRLB with K, lens, joints, clock unknown (%)",
    "theta_rel_error_vs_reference_final": "final ‖θ̂ − θ̂_r‖/‖θ̂_r‖ (%)",
    "pixel_error_rms_steady": "pixel RMS (px)",
    "pixel_error_true_rms_steady": "true pixel RMS (px)",
    "pixel_error_true_same_instant_rms_steady": "true pixel RMS, same instant (px)",
    "pixel_latency_lead_rms_steady": "latency's lead: the first's floor on p_d (px)",
    "pixel_noise_std_measured": "corner error RMS, p − p_true (px)",
    "rotation_error_mean_steady": "mean ‖e_ω‖ (rad)",
    "rotation_error_true_mean_steady": "true mean ‖e_ω‖ (rad)",
    "depth_tracking_error_max_steady_m": "max |z − z_d| (mm)",
    "depth_estimation_error_max_steady_m": "max |ẑ − z| (mm)",
    "base_path_error_max_steady_m": "max ‖x − x_d‖ in {B} (mm)",
}
MILLI = {k for k in TRACKING if k.endswith("_m")}  # shown in mm
PERCENT = {
    "theta_rel_error_vs_reference_final",
    "theta_crlb_rel",
    "theta_crlb_rel_nuisance_prior",
    "D_rel_error_final",
}  # in %
# efficiency over the runs of a group: RMS of the runs' error-over-bound ratios [95 % CI]
EFFICIENCY = {
    "theta_error_over_bound": "θ efficiency, RMS over runs [95 % CI]",
    "d34_error_over_bound": "d34 efficiency, RMS over runs [95 % CI]",
    "theta_error_over_nuisance_bound": "θ efficiency against the nuisance bound [95 % CI]",
    "d34_error_over_nuisance_bound": "d34 efficiency against the nuisance bound [95 % CI]",
}
METRIC_COLUMNS = [
    "status",
    "reason",
    "theta_rel_error_initial",
    "theta_rel_error_final",
    "theta_convergence_time_s",
    *TRACKING,
    "d34_crlb_m",
    "d34_error_over_bound",
    "d34_crlb_nuisance_prior_m",
    "theta_error_over_nuisance_bound",
    "d34_error_over_nuisance_bound",
    "psi_min_eig_frozen",
    "pixel_error_rms_after_30s",
    "depth_estimation_error_max_after_30s_m",
]


# per learnt nuisance, a JSON object a job (metrics.json's, its keys the nuisances' names)
KEYED_COLUMNS = ["nuisance_bound_std", "nuisance_error_over_bound"]


def _cell(v):
    if isinstance(v, dict):
        return json.dumps(v) if v else ""
    if isinstance(v, list):
        return json.dumps(v)
    return "" if v is None else v


def collect(out: Path) -> tuple[list[dict], list[str]]:
    """One row per job (overrides + metrics) and the grid axes, from sweep.json and the jobs."""
    sweep = json.loads((out / "sweep.json").read_text(encoding="utf-8"))
    cased = any("case" in job["overrides"] for job in sweep["jobs"])  # cases, or effects'
    axes = (["case"] if cased else []) + list(sweep["spec"].get("grid") or {})
    rows = []
    for job in sweep["jobs"]:
        mfile = out / "jobs" / job["id"] / "metrics.json"
        metrics = (
            json.loads(mfile.read_text(encoding="utf-8"))
            if mfile.is_file()
            else {"status": "pending"}
        )
        ok = (
            metrics.get("status") == "completed"
            and float(metrics.get("theta_rel_error_final") or np.inf) < SUCCESS_REL_ERROR
        )
        rows.append(
            {
                "job_id": job["id"],
                **{a: job["overrides"].get(a) for a in axes},
                **{k: metrics.get(k) for k in METRIC_COLUMNS},
                **{k: metrics.get(k) or {} for k in KEYED_COLUMNS},
                "success": ok,
            }
        )
    return rows, axes


def write_csv(rows: list[dict], axes: list[str], path: Path) -> None:
    cols = ["job_id", *axes, *METRIC_COLUMNS, "success", *KEYED_COLUMNS]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in sorted(rows, key=lambda r: r["job_id"]):
        w.writerow([_cell(r.get(c)) for c in cols])
    path.write_text(buf.getvalue(), encoding="utf-8")


def _q(x: list[float | None]) -> tuple[float, float, float]:
    a = np.asarray([v for v in x if v is not None], float)
    if len(a) == 0:
        return (np.nan, np.nan, np.nan)
    q25, q50, q75 = (float(v) for v in np.percentile(a, [25, 50, 75]))
    return q25, q50, q75


def _text(value) -> str:
    """A grid value as the summary shows it (JSON, non-ASCII kept: D̂_r, not D\\u0302_r)."""
    return json.dumps(value, ensure_ascii=False)


def _ordered(values: set[str], axis: str, rows: list[dict]) -> list[str]:
    """Grid values sorted; cases in the order the sweep file lists them."""
    if axis == "case":
        return list(dict.fromkeys(_text(r["case"]) for r in rows))
    try:  # numbers in numeric order (2 before 10)
        return sorted(values, key=lambda v: float(json.loads(v)))
    except (TypeError, ValueError):
        return sorted(values)


def _group(axis: str, value: str, sel: list[dict]) -> dict:
    done = [r for r in sel if r["status"] in ("completed", "failed")]
    e25, e50, e75 = _q([r["theta_rel_error_final"] for r in done])
    c25, c50, c75 = _q([r["theta_convergence_time_s"] for r in done])
    return {
        "axis": axis,
        "value": value,
        "jobs": len(sel),
        "finished": len(done),
        "success_rate": (sum(r["success"] for r in done) / len(done)) if done else None,
        "theta_rel_error_final_median": e50,
        "theta_rel_error_final_iqr": (e25, e75),
        "convergence_time_median_s": c50,  # over the jobs that converged
        "convergence_time_iqr_s": (c25, c75),
        "converged": sum(r["theta_convergence_time_s"] is not None for r in done),
        "tracking": {k: _q([r.get(k) for r in done]) for k in TRACKING},  # (q25, q50, q75)
        "efficiency": {k: rms_over_runs([r.get(k) for r in done]) for k in EFFICIENCY},
        "nuisances": _nuisance_efficiency(done),
    }


def _nuisance_efficiency(done: list[dict]) -> dict:
    """Per learnt nuisance (metrics' nuisance_error_over_bound): the RMS over runs of its error
    over the Bayesian bound's marginal [95 % CI]."""
    names = list(dict.fromkeys(n for r in done for n in r.get("nuisance_error_over_bound") or {}))
    return {
        n: rms_over_runs([(r.get("nuisance_error_over_bound") or {}).get(n) for r in done])
        for n in names
    }


def summary(rows: list[dict], axes: list[str]) -> list[dict]:
    """Per value of each grid axis, then (with two or more axes besides ``seed``) per joint
    cell of those axes: jobs, success rate, median and IQR of the final error, of the
    convergence time and of the tracking metrics."""
    out = []
    for axis in axes or [None]:  # type: ignore[list-item]  # None: one group of every job
        values = _ordered({_text(r[axis]) for r in rows}, axis, rows) if axis else ["all"]
        for v in values:
            sel = [r for r in rows if axis is None or _text(r[axis]) == v]
            out.append(_group(axis or "(all)", v, sel))
    joint = [a for a in axes if a != "seed"]
    if len(joint) >= 2:
        key = lambda r: " · ".join(_text(r[a]) for a in joint)  # noqa: E731
        for v in list(dict.fromkeys(key(r) for r in rows)):
            out.append(_group(" × ".join(joint), v, [r for r in rows if key(r) == v]))
    return out


def _row(*cells) -> str:
    """A Markdown table row; a | inside a cell (|z − z_d|, a case named a|b) escaped."""
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"


def _rule(n: int) -> str:
    return "|" + "---|" * n


def write_summary(summ: list[dict], path: Path) -> None:
    head = ["axis", "value", "jobs", "success (θ err < 1 % at end)", "final ‖θ̃‖/‖θ‖ median [IQR]"]
    lines = [
        _row(*head, "convergence time median [IQR] (s), of the jobs that reach < 1 %"),
        _rule(6),
    ]
    for s in summ:
        rate = "—" if s["success_rate"] is None else f"{100 * s['success_rate']:.0f} %"
        e, (e1, e2) = s["theta_rel_error_final_median"], s["theta_rel_error_final_iqr"]
        c, (c1, c2) = s["convergence_time_median_s"], s["convergence_time_iqr_s"]
        n_conv = s.get("converged", 0)
        conv = f"{c:.3g} [{c1:.3g}, {c2:.3g}] (n = {n_conv})" if n_conv else "— (none)"
        err = "—" if np.isnan(e) else f"{100 * e:.3g} % [{100 * e1:.3g}, {100 * e2:.3g}]"
        lines.append(_row(s["axis"], s["value"], f"{s['finished']}/{s['jobs']}", rate, err, conv))
    lines += ["", _row("axis", "value", *TRACKING.values()), _rule(2 + len(TRACKING))]
    for s in summ:
        cells = []
        for k, (a, m, b) in (s.get("tracking") or {}).items():
            f = 1e3 if k in MILLI else 100.0 if k in PERCENT else 1.0
            cells.append("—" if np.isnan(m) else f"{f * m:.3g} [{f * a:.3g}, {f * b:.3g}]")
        lines.append(_row(s["axis"], s["value"], *cells))
    lines += ["", _row("axis", "value", *EFFICIENCY.values()), _rule(2 + len(EFFICIENCY))]
    for s in summ:
        eff = s.get("efficiency") or {}
        lines.append(_row(s["axis"], s["value"], *(format_rms(eff.get(k)) for k in EFFICIENCY)))
    names = list(dict.fromkeys(n for s in summ for n in s.get("nuisances") or {}))
    if names:
        lines += [
            "",
            "Learnt nuisances: RMS over runs of (ν̂ − ν) / the Bayesian nuisance bound's "
            "marginal [95 % CI]",
            "",
            _row("axis", "value", *names),
            _rule(2 + len(names)),
        ]
        for s in summ:
            nu = s.get("nuisances") or {}
            lines.append(_row(s["axis"], s["value"], *(format_rms(nu.get(n)) for n in names)))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def error_curves(out: Path, rows: list[dict], every: int = 15):
    """t (T,) and ‖θ̃‖/‖θ‖ (jobs, T) decimated to 2 Hz, from each finished job's log."""

    curves: list[np.ndarray | None] = []
    t_ref = None
    for r in rows:
        log_path = out / "jobs" / r["job_id"] / "log.mcap"
        if r["status"] != "completed" or not log_path.is_file():
            curves.append(None)
            continue
        try:
            log = read_log(
                log_path, {topics.TICK: ["t", "theta_hat"], topics.GROUND_TRUTH: ["theta"]}
            )
        except Exception as exc:  # a damaged log (any decoding error): that job's curve only
            print(
                f"warning: {log_path} is damaged ({type(exc).__name__}: {exc}); its curve is "
                f"left out of the figures (clhbvs salvage {log_path.parent} repairs it)",
                file=sys.stderr,
            )
            curves.append(None)
            continue
        th_hat, th = log[topics.TICK]["theta_hat"], log[topics.GROUND_TRUTH]["theta"]
        rel = np.linalg.norm(th_hat - th, axis=1) / np.linalg.norm(th, axis=1)
        t = log[topics.TICK]["t"][::every]
        t_ref = t if t_ref is None or len(t) > len(t_ref) else t_ref
        curves.append(rel[::every])
    return t_ref, curves


def write_plots(out: Path, rows: list[dict], axes: list[str]) -> list[Path]:
    # lazy: matplotlib only when plots are drawn (`clhbvs sweep --no-plots` does without)
    from clhbvs.report.figures import STYLE, plt, save_figure
    from clhbvs.report.labels import field_label, value_label

    group_axis = axes[0] if axes else None
    groups = sorted({json.dumps(r[group_axis]) for r in rows}) if group_axis else ["all"]
    t, curves = error_curves(out, rows)
    written: list[Path] = []
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(7, 4))
        for g in groups:
            sel = [
                c
                for r, c in zip(rows, curves)
                if c is not None
                and len(c) == len(t)
                and (group_axis is None or json.dumps(r[group_axis]) == g)
            ]
            if not sel:
                continue
            arr = 100 * np.maximum(np.array(sel), 1e-12)
            q10, q25, q50, q75, q90 = np.percentile(arr, [10, 25, 50, 75, 90], axis=0)
            (line,) = ax.semilogy(
                t,
                q50,
                label=f"{value_label(group_axis, g)} (median, n = {len(sel)})"
                if group_axis
                else f"median, n = {len(sel)}",
            )
            ax.fill_between(t, q25, q75, color=line.get_color(), alpha=0.3, lw=0)
            ax.fill_between(t, q10, q90, color=line.get_color(), alpha=0.12, lw=0)
        ax.axhline(100 * SUCCESS_REL_ERROR, color="0.4", ls="--", lw=0.8)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(r"$\|\tilde\theta\| / \|\theta\|$ (%)")
        ax.set_title("parameter error over time: median, IQR and 10–90 % band")
        ax.legend()
        save_figure(fig, out, "theta_error_bands", written)

        fig, axs = plt.subplots(1, 2, figsize=(10, 4))
        for gi, g in enumerate(groups):
            sel = [
                r
                for r in rows
                if r["status"] == "completed"
                and (group_axis is None or json.dumps(r[group_axis]) == g)
            ]
            final = [100 * r["theta_rel_error_final"] for r in sel]
            axs[0].scatter(
                np.full(len(final), gi) + np.linspace(-0.15, 0.15, len(final)),
                final,
                s=10,
                alpha=0.7,
            )
            conv = [
                (100 * r["theta_rel_error_initial"], r["theta_convergence_time_s"])
                for r in sel
                if r["theta_convergence_time_s"] is not None
            ]
            if conv:
                label = value_label(group_axis, g) if group_axis else None
                axs[1].scatter(*zip(*conv), s=12, alpha=0.7, label=label)
        axs[0].set_yscale("log")
        ticks = [value_label(group_axis, g, short=True) if group_axis else g for g in groups]
        axs[0].set_xticks(range(len(groups)), ticks)
        axs[0].set_xlabel(field_label(group_axis) if group_axis else "")
        axs[0].set_ylabel(r"final $\|\tilde\theta\| / \|\theta\|$ (%)")
        axs[0].axhline(100 * SUCCESS_REL_ERROR, color="0.4", ls="--", lw=0.8)
        axs[1].set_xlabel(r"initial $\|\tilde\theta\| / \|\theta\|$ (%)")
        axs[1].set_ylabel("convergence time to < 1 % (s)")
        if axs[1].has_data():
            axs[1].legend()
        save_figure(fig, out, "final_error_and_convergence", written)
        if any(r.get("theta_crlb_rel") for r in rows):
            _error_vs_bound(out, rows, group_axis, groups, plt, save_figure, written)
    return written


def _error_vs_bound(out, rows, group_axis, groups, plt, save_figure, written) -> None:
    """Final ‖θ̃‖/‖θ‖ against each job's Cramér–Rao bound (log–log): on the diagonal an
    estimator is efficient; far above it, it wastes information or is biased."""
    from clhbvs.report.labels import value_label

    fig, ax = plt.subplots(figsize=(6, 4.5))
    lo, hi = np.inf, 0.0
    for g in groups:
        pts = [
            (100 * r["theta_crlb_rel"], 100 * r["theta_rel_error_final"])
            for r in rows
            if r["status"] == "completed"
            and r.get("theta_crlb_rel")
            and (group_axis is None or json.dumps(r[group_axis]) == g)
        ]
        if pts:
            x, y = np.array(pts).T
            ax.scatter(
                x, y, s=10, alpha=0.7, label=value_label(group_axis, g) if group_axis else None
            )
            lo, hi = min(lo, x.min(), y.min()), max(hi, x.max(), y.max())
    span = np.array([lo / 2, hi * 2])
    ax.plot(span, span, color="0.3", lw=0.8, label="error = bound")
    ax.plot(span, 1.5 * span, color="0.3", lw=0.8, ls="--", label="1.5 × bound")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"Cramér–Rao bound $\sqrt{\mathrm{tr}\,F^{-1}} / \|\theta\|$ (%)")
    ax.set_ylabel(r"final $\|\tilde\theta\| / \|\theta\|$ (%)")
    ax.set_title("final error against the information limit of each job's data")
    ax.legend(fontsize=8)
    save_figure(fig, out, "error_vs_bound", written)


def aggregate(out: Path, plots: bool = True) -> tuple[list[dict], list[dict]]:
    rows, axes = collect(out)
    write_csv(rows, axes, out / "sweep.csv")
    summ = summary(rows, axes)
    write_summary(summ, out / "summary.md")
    atomic_write_json(out / "summary.json", summ)
    if plots:
        write_plots(out, rows, axes)
    return rows, summ
