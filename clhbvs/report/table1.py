"""Table I of the paper (ẑ, z, z_d and the parameter error at eight instants) with this run's
values beside the paper's, as Markdown, CSV and LaTeX. Values come from ``metrics.json``.

The paper's last row is ‖θ̂ − θ̂_r‖/‖θ̂_r‖ against the calibrated θ̂_r (a lab has no true θ; see
NOTES.md); this table gives that row and the error against the simulator's truth, ‖θ̃‖/‖θ‖.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

PAPER_TABLE1 = {  # t (s): (ẑ, z, z_d in m, ‖θ̃‖/‖θ‖ (no truth in a lab), ‖θ̂ − θ̂_r‖/‖θ̂_r‖ in %)
    31: (1.48, 1.49, 1.50, None, 4.88),
    42: (1.51, 1.52, 1.53, None, 4.87),
    53: (1.53, 1.54, 1.54, None, 4.88),
    64: (1.51, 1.52, 1.51, None, 4.88),
    75: (1.47, 1.48, 1.46, None, 4.88),
    86: (1.40, 1.41, 1.40, None, 4.88),
    95: (1.46, 1.47, 1.45, None, 4.88),
    100: (1.40, 1.42, 1.43, None, 4.88),
}
VALUES = ["z_hat_m", "z_m", "z_d_m", "theta_rel_error_pct", "theta_rel_error_vs_reference_pct"]
COLUMNS = ["t_s", *VALUES, *(f"paper_{k}" for k in VALUES)]


def table1_rows(metrics: dict) -> list[dict]:
    rows = []
    for r in metrics["table1"]:
        paper = PAPER_TABLE1.get(int(round(r["t_s"])), (None,) * len(VALUES))
        rows.append({k: r.get(k) for k in ("t_s", *VALUES)})  # older metrics lack a key
        rows[-1].update(zip((f"paper_{k}" for k in VALUES), paper))
    return rows


def _fmt(v, digits: int) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def write_table1(metrics: dict, out: Path) -> list[Path]:
    rows = table1_rows(metrics)
    ts = [f"{r['t_s']:g}" for r in rows]
    lines = [
        ("ẑ (m)", "z_hat_m", 3),
        ("z (m)", "z_m", 3),
        ("z_d (m)", "z_d_m", 3),
        ("‖θ̃‖/‖θ‖, vs truth (%)", "theta_rel_error_pct", 3),
        ("‖θ̂ − θ̂_r‖/‖θ̂_r‖ (%)", "theta_rel_error_vs_reference_pct", 3),
    ]
    md = ["| t (s) | " + " | ".join(ts) + " |", "|---|" + "---|" * len(ts)]
    for name, key, d in lines:
        md.append(f"| {name} | " + " | ".join(_fmt(r[key], d) for r in rows) + " |")
        md.append(
            f"| {name}, paper | " + " | ".join(_fmt(r["paper_" + key], 2) for r in rows) + " |"
        )
    (out / "table1.md").write_text(
        "Table I: estimated, current and desired depths of Q_e and the relative parameter error "
        "(this run, and the paper's values)\n\n" + "\n".join(md) + "\n",
        encoding="utf-8",
    )
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows({k: r[k] for k in COLUMNS} for r in rows)
    (out / "table1.csv").write_text(buf.getvalue(), encoding="utf-8")
    tex_names = {
        "z_hat_m": r"$\hat z$ (m)",
        "z_m": r"$z$ (m)",
        "z_d_m": r"$z_d$ (m)",
        "theta_rel_error_pct": r"$\|\tilde\theta\|/\|\theta\|$ (\%)",
        "theta_rel_error_vs_reference_pct": r"$\|\hat\theta-\hat\theta_r\|/\|\hat\theta_r\|$ (\%)",
    }
    tex = [
        r"\begin{tabular}{l" + "r" * len(ts) + "}",
        r"\hline",
        "Time (s) & " + " & ".join(ts) + r" \\",
        r"\hline",
    ]
    for _, key, d in lines:
        tex.append(tex_names[key] + " & " + " & ".join(_fmt(r[key], d) for r in rows) + r" \\")
        tex.append(
            tex_names[key]
            + ", paper & "
            + " & ".join(_fmt(r["paper_" + key], 2) for r in rows)
            + r" \\"
        )
    tex += [r"\hline", r"\end{tabular}"]
    (out / "table1.tex").write_text("\n".join(tex).replace("—", "--") + "\n", encoding="utf-8")
    return [out / "table1.md", out / "table1.csv", out / "table1.tex"]
