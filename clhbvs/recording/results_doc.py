"""The run's results beside the paper's, as the Rerun view's results panel shows them (Markdown):
metrics.json's figures against the real robot's steady values (Sec. IV) and Table I's last
column. The simulation also knows the truth the paper could not measure (‖θ̃‖/‖θ‖, d34)."""

from __future__ import annotations

import math

# Sec. IV of the paper, the real robot's steady state (docs/results.md's last row)
PAPER = {
    "theta_rel_error_vs_reference_final": "4.88 %",
    "pixel_error_rms_steady": "≈ 0.4 px",
    "rotation_error_mean_steady": "≈ 0.1 rad",
    "depth_tracking_error_max_steady_m": "≈ 2 cm",
    "depth_estimation_error_max_steady_m": "< 2 cm",
}
ROWS = (  # (metric, what it is, unit: scale and suffix)
    ("theta_rel_error_final", "final ‖θ̃‖/‖θ‖ (d34 left out)", 100.0, " %"),
    ("d34_error_final_m", "final d̂34 − d34", 1e3, " mm"),
    ("theta_rel_error_vs_reference_final", "final ‖θ̂ − θ̂_r‖/‖θ̂_r‖", 100.0, " %"),
    ("theta_convergence_time_s", "θ within 1 % from", 1.0, " s"),
    ("pixel_error_rms_steady", "pixel error, RMS (measured)", 1.0, " px"),
    ("pixel_error_true_rms_steady", "pixel error, RMS (true)", 1.0, " px"),
    ("rotation_error_mean_steady", "mean ‖e_ω‖", 1.0, " rad"),
    ("depth_tracking_error_max_steady_m", "max |z − z_d|", 1e3, " mm"),
    ("depth_estimation_error_max_steady_m", "max |ẑ − z|", 1e3, " mm"),
    ("theta_error_over_bound", "‖θ̃‖ ÷ its Cramér–Rao bound (one draw)", 1.0, ""),
)


def _value(v, scale: float, suffix: str, fmt: str = ".3g") -> str:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return "—"
    return f"{scale * v:{fmt}}{suffix}"


def results_markdown(metrics: dict) -> str:
    """A Markdown table of the run's metrics beside the paper's values (steady: from the
    freeze of Ψ_e)."""
    lines = [
        f"**{metrics.get('status', '?')}** run, {metrics.get('sim_duration_s', 0):g} s; steady "
        f"from {metrics.get('steady_from_s', 0):g} s",
        "",
        "| | this run | the paper (real robot) |",
        "|---|---|---|",
    ]
    for key, name, scale, suffix in ROWS:
        cell = _value(metrics.get(key), scale, suffix)
        lines.append(f"| {name.replace('|', '∣')} | {cell} | {PAPER.get(key, '— (no truth)')} |")
    last = (metrics.get("table1") or [{}])[-1]
    if last:
        ours = ", ".join(_value(last.get(k), 1.0, "", ".3f") for k in ("z_hat_m", "z_m", "z_d_m"))
        t = last.get("t_s", 0)
        paper = "1.40, 1.42, 1.43" if round(t) == 100 else "—"  # Table I, 100 s
        lines.append(f"| ẑ, z, z_d at {t:g} s (m) | {ours} | {paper} |")
    return "\n".join(lines) + "\n"
