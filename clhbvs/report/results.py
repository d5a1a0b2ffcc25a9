"""Results as code: every generated results table of the docs, the sweep that measures it and how
its cells are computed from that sweep's jobs.

A table lives in a Markdown file between ``<!-- results:NAME -->`` and ``<!-- results:end -->``.
Its numbers come from a small CSV kept in the repo, ``docs/results/<sweep name>.csv`` (the
columns of the sweep's sweep.csv the tables read, a row a job); ``clhbvs results`` rewrites the
tables from those CSVs (``--sweeps-dir`` first refreshes them from finished sweeps), ``--check``
says which table differs, and a test keeps them equal.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from clhbvs.report.efficiency import rms_over_runs

RESULTS_DIR = Path("docs") / "results"
DOCS = ("README.md", "docs")  # where tables may live: a file, or every .md in a folder
BEGIN, END = "<!-- results:{} -->\n", "<!-- results:end -->"
_UNITS = {"%": (100.0, " %"), "mm": (1e3, " mm"), "px": (1.0, " px"), "rad": (1.0, " rad")}


@dataclass(frozen=True)
class Col:
    """A column: a metric of metrics.json, its unit and the statistic over a row's runs —
    ``median`` [IQR] (``abs``: of the magnitude), or ``rms`` (the RMS over runs of an
    error-over-bound ratio [95 % CI], efficiency.py)."""

    header: str
    metric: str
    unit: str = ""
    stat: str = "median"  # median | abs | rms | share (of runs below ``below``) | reached
    iqr: bool = True
    below: float = 0.0  # share: the threshold


@dataclass(frozen=True)
class Table:
    name: str
    sweep: str  # the sweep file, from the repository's root
    by: tuple[str, ...]  # the sweep axes whose values make the rows (grid fields or "case")
    rows: tuple[tuple[tuple[str, ...], str], ...]  # (values of the axes in sweep.csv, label)
    cols: tuple[Col, ...]
    first: str = "method"  # the first column's header
    quoted: tuple[tuple[str, ...], ...] = ()  # rows of numbers quoted from elsewhere (the paper)
    needs: str = ""  # an optional backend its sweep needs ("visp": `make visp`)


THETA = Col("final ‖θ̃‖/‖θ‖", "theta_rel_error_final", "%")
D34 = Col("\\|d̂34 − d34\\|", "d34_error_final_m", "mm", "abs")
ZHAT = Col("max \\|ẑ − z\\|", "depth_estimation_error_max_steady_m", "mm")
VS_REF = Col("‖θ̂ − θ̂_r‖/‖θ̂_r‖", "theta_rel_error_vs_reference_final", "%", iqr=False)
PIX = Col("pixel RMS", "pixel_error_rms_steady", "px", iqr=False)
PIX_TRUE = Col("true pixel RMS", "pixel_error_true_rms_steady", "px", iqr=False)
EW = Col("mean ‖e_ω‖", "rotation_error_mean_steady", "rad", iqr=False)
EW_TRUE = Col("true mean ‖e_ω‖", "rotation_error_true_mean_steady", "rad", iqr=False)
ZD = Col("max \\|z − z_d\\|", "depth_tracking_error_max_steady_m", "mm", iqr=False)
NOISE = Col("corner error RMS", "pixel_noise_std_measured", "px", iqr=False)
XD = Col("max ‖x − x_d‖ in {B}", "base_path_error_max_steady_m", "mm", iqr=False)
PAPER_ROW = ("the paper (real robot), CL-HBVS", "—", "4.88 %", "≈ 0.4 px", "—", "≈ 0.1 rad")

_WAYS = (
    "as a lab knows",
    "as a lab knows, 30 frames",
    "exact reference image",
    "path facing the true camera",
    "idealised",
)
_REFERENCE_COLS = (
    THETA,
    Col("true mean ‖e_ω‖", "rotation_error_true_mean_steady", "rad"),
    Col("max \\|z − z_d\\|", "depth_tracking_error_max_steady_m", "mm"),
    Col("max ‖x − x_d‖ in {B}", "base_path_error_max_steady_m", "mm"),
)

TABLES = (
    Table(
        "lab-designed",
        "configs/sweeps/lab-designed.yaml",
        ("case",),
        (
            (("kind bundle",), "**kind bundle**"),
            (("calibrated",), "the procedure calibration"),
        ),
        (
            THETA,
            D34,
            ZHAT,
            Col("max \\|z − z_d\\|", "depth_tracking_error_max_steady_m", "mm"),
            Col("θ efficiency", "theta_error_over_nuisance_bound", stat="rms"),
            Col("d34 efficiency", "d34_error_over_nuisance_bound", stat="rms"),
        ),
        first="method on `lab-designed.yaml`",
    ),
    Table(
        "monte-carlo",
        "configs/sweeps/monte-carlo.yaml",
        ("camera.pixel_noise_std_px",),
        tuple(((f"{v}",), f"{v:g} px") for v in (0.0, 0.5, 1.0)),
        (
            Col(
                "success: ‖θ̃‖/‖θ‖ < 1 % at 100 s", "theta_rel_error_final", stat="share", below=0.01
            ),
            THETA,
            Col("time to < 1 % (s)", "theta_convergence_time_s", stat="reached"),
        ),
        first="pixel noise",
    ),
    *(
        Table(
            f"reference-knowledge{suffix}",
            f"configs/sweeps/reference-knowledge{suffix}.yaml",
            ("case",),
            tuple(((way,), way) for way in _WAYS),
            _REFERENCE_COLS,
            first=f"{config}: reference image and path",
        )
        for suffix, config in (("", "paper.yaml"), ("-lab", "lab.yaml"))
    ),
    Table(
        "rendered",
        "configs/sweeps/rendered.yaml",
        ("case",),
        (
            (("ideal, 0.2 px noise",), "ideal, 0.2 px noise"),
            (("rendered, 2 grey levels",), "**rendered**, 2 grey levels"),
            (("rendered, true d34",), "rendered, `estimator.d34=truth`"),
        ),
        (THETA, VS_REF, PIX, PIX_TRUE, EW, EW_TRUE, ZD, ZHAT),
        first="camera",
    ),
    Table(
        "detectors",
        "configs/sweeps/detectors.yaml",
        ("case",),
        (
            (("clhbvs",), "ours (OpenCV ArUco + edge refinement)"),
            (("visp",), "ViSP 3.5 `vpDetectorAprilTag`"),
        ),
        (NOISE, THETA, VS_REF, PIX_TRUE, EW_TRUE, ZHAT),
        first="detector",
        needs="visp",
    ),
    Table(
        "lab-rendered",
        "configs/sweeps/lab-rendered.yaml",
        ("estimator.kind",),
        (
            (("composite",), "**CL-HBVS**"),
            (("fixed",), "calibrated (the lab's procedure)"),
        ),
        (THETA, ZHAT, PIX, EW, ZD, XD),
    ),
    Table(
        "gradient-gain",
        "configs/sweeps/gradient-gain.yaml",
        ("estimator.gamma",),
        tuple(
            (
                (g,),
                f"**γ = {g[:-2]}** (compare's)"
                if g == "50.0"
                else f"γ = {g.rstrip('0').rstrip('.')}",
            )
            for g in ("0.4", "2.0", "10.0", "50.0", "250.0")
        ),
        (
            THETA,
            ZHAT,
            PIX,
            Col("not diverged", "theta_rel_error_final", stat="share", below=1.0),
        ),
        first="gradient baseline's gain",
    ),
    Table(
        "desired-through",
        "configs/sweeps/desired-through.yaml",
        ("trajectory.desired_through", "estimator.kind"),
        tuple(
            ((through, kind), f"{where} · {method}")
            for through, where in (("reference", "p_d through D̂_r"), ("truth", "through the truth"))
            for kind, method in (
                ("composite", "CL-HBVS"),
                ("fixed", "calibrated"),
                ("gradient", "gradient"),
            )
        ),
        (THETA, VS_REF, PIX, PIX_TRUE, EW, EW_TRUE, ZD, ZHAT, XD),
        first="desired features, method",
        quoted=(PAPER_ROW + ("—", "≈ 2 cm", "< 2 cm", "—"),),
    ),
    Table(
        "paper-methods",
        "configs/sweeps/paper-seeds.yaml",
        ("estimator.kind",),
        (
            (("composite",), "CL-HBVS (`configs/paper.yaml`)"),
            (("fixed",), "calibrated (ViSP-style)"),
            (("gradient",), "adaptive HBVS (gradient, γ = 0.4)"),
        ),
        (THETA, D34, ZHAT, VS_REF, PIX),
        quoted=(("the paper (real robot), CL-HBVS", "—", "—", "< 2 cm", "4.88 %", "≈ 0.4 px"),),
    ),
    Table(
        "lab-methods",
        "configs/sweeps/lab-bundle.yaml",
        ("case",),
        (
            (("kind ml",), "kind ml (the pose alone)"),
            (("kind bundle",), "**kind bundle** (the pose, K, lens, joints, clock, tag)"),
            (("calibrated",), "the procedure calibration"),
        ),
        (
            THETA,
            D34,
            ZHAT,
            Col("θ efficiency", "theta_error_over_nuisance_bound", stat="rms"),
            Col("d34 efficiency", "d34_error_over_nuisance_bound", stat="rms"),
        ),
        first="method on `lab.yaml`",
    ),
)


def sweep_name(table: Table, root: Path = Path(".")) -> str:
    """The sweep's own name (its file's ``name:``, else the file's stem): its directory under
    runs/sweeps/ and its CSV's under docs/results/."""
    import yaml

    path = root / table.sweep
    try:
        spec = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError:
        spec = None
    name = spec.get("name") if isinstance(spec, dict) else None
    return str(name or path.stem)


def _number(x: float, unit: str) -> str:
    """Three significant figures, trailing zeros kept (0.100, not 0.1)."""
    scale, _ = _UNITS.get(unit, (1.0, ""))
    return f"{scale * x:#.3g}".rstrip(".")


def cell(col: Col, values: list[float]) -> str:
    """A row's cell: median [IQR] (or the RMS over runs [95 % CI]) of its runs' values; share:
    the runs whose value is below ``col.below`` (k/n and %); reached: median [IQR] over the
    runs that have a value at all (a convergence time), with their count."""
    if col.stat == "share":
        a = np.asarray(values, float)
        k = int(np.sum(np.isfinite(a) & (a < col.below)))
        return f"{k}/{len(a)} ({100 * k / len(a):.0f} %)" if len(a) else "—"
    if col.stat == "reached":
        a = np.asarray(values, float)
        a = a[np.isfinite(a)]
        if len(a) == 0:
            return "— (none)"
        q25, q50, q75 = np.percentile(a, [25, 50, 75])
        u = col.unit
        return f"{_number(q50, u)} [{_number(q25, u)}, {_number(q75, u)}] (n = {len(a)})"
    if col.stat == "rms":
        r = rms_over_runs(list[float | None](values))
        return "—" if r is None else f"{r[0]:.2f} [{r[1]:.2f}, {r[2]:.2f}]"
    a = np.asarray(values, float)
    a = np.abs(a) if col.stat == "abs" else a
    a = a[np.isfinite(a)]
    if len(a) == 0:
        return "—"
    q25, q50, q75 = np.percentile(a, [25, 50, 75])
    suffix = _UNITS.get(col.unit, (1.0, ""))[1]
    iqr = f" [{_number(q25, col.unit)}, {_number(q75, col.unit)}]" if col.iqr else ""
    return f"{_number(q50, col.unit)}{suffix}{iqr}"


def _float(text: str) -> float:
    return float(text) if text not in ("", "None") else float("nan")


def render(table: Table, rows: list[dict[str, str]]) -> str:
    """The table's Markdown from the sweep's rows (sweep.csv's, as text), with the command that
    regenerates it."""
    lines = [
        f"| {table.first} | runs | " + " | ".join(c.header for c in table.cols) + " |",
        "|---|---|" + "---|" * len(table.cols),
    ]
    counts = []
    for values, label in table.rows:
        sel = [
            r
            for r in rows
            if tuple(r[a] for a in table.by) == values and r["status"] in ("completed", "failed")
        ]
        counts.append(len(sel))
        cells = [cell(c, [_float(r[c.metric]) for r in sel]) for c in table.cols]
        lines.append(f"| {label} | {len(sel)} | " + " | ".join(cells) + " |")
    for quoted in table.quoted:
        lines.append(f"| {quoted[0]} | | " + " | ".join(quoted[1:]) + " |")
    lines += [
        "",
        f"*Median [IQR] over the runs of a row (an efficiency: the RMS over runs of the error over "
        f"its bound [95 % CI]). `clhbvs sweep {table.sweep}`, then `clhbvs results --sweeps-dir "
        f"runs/sweeps` (`make results` does both for every table).*",
    ]
    return "\n".join(lines) + "\n"


def metrics_of(sweep: str) -> list[str]:
    """The columns of a sweep's CSV the tables read."""
    cols = ["job_id", "status"]
    for t in TABLES:
        if t.sweep == sweep:
            cols += [*t.by, *(c.metric for c in t.cols)]
    return list(dict.fromkeys(cols))


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def refresh(sweeps_dir: Path, root: Path) -> list[Path]:
    """Copy the columns the tables read from each finished sweep's sweep.csv into
    docs/results/<name>.csv; the CSVs written."""
    written = []
    for table in {t.sweep: t for t in TABLES}.values():
        sweep, name = table.sweep, sweep_name(table, root)
        src = sweeps_dir / name / "sweep.csv"
        if not src.is_file():
            continue
        cols = metrics_of(sweep)
        buf = io.StringIO()
        w = csv.DictWriter(buf, cols, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        w.writerows(read_rows(src))
        dest = root / RESULTS_DIR / f"{name}.csv"
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_text(buf.getvalue(), encoding="utf-8")
        written.append(dest)
    return written


def doc_files(root: Path) -> list[Path]:
    out = []
    for d in DOCS:
        p = root / d
        out += sorted(p.glob("*.md")) if p.is_dir() else [p]
    return out


def markers(text: str) -> list[str]:
    return re.findall(r"<!-- results:([\w-]+) -->", text)


def generated(root: Path) -> dict[str, str]:
    """Every table's Markdown from the committed CSVs."""
    return {
        t.name: render(t, read_rows(root / RESULTS_DIR / f"{sweep_name(t, root)}.csv"))
        for t in TABLES
    }


def rewrite(root: Path, check: bool = False) -> list[str]:
    """Put every table into its doc (or, with ``check``, only compare): the names of the tables
    that differed."""
    tables, differ = generated(root), []
    for path in doc_files(root):
        text = path.read_text(encoding="utf-8")
        new = text
        for name in markers(text):
            if name == "end":
                continue
            if name not in tables:
                raise ValueError(
                    f"{path}: results table {name!r} is not one of clhbvs.report.results.TABLES "
                    f"({', '.join(tables)})"
                )
            begin = BEGIN.format(name)
            head, rest = new.split(begin, 1)
            old, tail = rest.split(END, 1)
            if old != tables[name]:
                differ.append(name)
            new = head + begin + tables[name] + END + tail
        if new != text and not check:
            path.write_text(new, encoding="utf-8")
    return differ
