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
import json
import re
from pathlib import Path

import numpy as np

from clhbvs.report.efficiency import rms_over_runs
from clhbvs.report.results_tables import TABLES
from clhbvs.report.study_tables import render_study
from clhbvs.report.table_kinds import (
    AnyTable,
    CalibrationTable,
    Col,
    KeyedTable,
    RunTable,
    StudyTable,
    Table,
)

__all__ = [
    "TABLES",
    "CalibrationTable",
    "Col",
    "KeyedTable",
    "RunTable",
    "Table",
    "cell",
    "render",
    "rewrite",
    "refresh",
]

RESULTS_DIR = Path("docs") / "results"
DOCS = ("README.md", "docs")  # where tables may live: a file, or every .md in a folder
BEGIN, END = "<!-- results:{} -->\n", "<!-- results:end -->"
_UNITS = {"%": (100.0, " %"), "mm": (1e3, " mm"), "px": (1.0, " px"), "rad": (1.0, " rad")}


def sweep_name(table: Table | KeyedTable, root: Path = Path(".")) -> str:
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
    """Three significant figures, trailing zeros kept (0.100, not 0.1); from 1000 on, whole
    numbers (1117, not 1.12e+03)."""
    scale, _ = _UNITS.get(unit, (1.0, ""))
    v = scale * x
    return f"{v:.0f}" if abs(v) >= 999.5 else f"{v:#.3g}".rstrip(".")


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


def _render_run(table: RunTable, rows: list[dict[str, str]]) -> str:
    """A run table: its cells (row, col, value) laid out by the table's rows and columns."""
    value = {(r["row"], r["col"]): r["value"] for r in rows}
    lines = [
        f"| {table.first} | " + " | ".join(h for _, h, _ in table.cols) + " |",
        "|---|" + "---|" * len(table.cols),
    ]
    for key, label in table.rows:
        cells = []
        for col, _, unit in table.cols:
            if (key, col) not in value:
                raise ValueError(
                    f"{RESULTS_DIR / table.name}.csv: no cell ({key!r}, {col!r}) of results "
                    f"table {table.name!r} (run clhbvs results --runs)"
                )
            v = value[key, col]
            cells.append("—" if v == "" else _number(float(v), unit) + _UNITS[unit][1])
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    what = "√tr(CRLB)/‖θ‖" if table.source == "bounds" else "θ: √tr(CRLB)/‖θ‖, d34: its std"
    note = (
        f"*`{table.command()}` prints them ({what}, at {table.sigma_px:g} px); `clhbvs results "
        "--runs` reruns the run and rewrites the table.*"
    )
    return "\n".join([*lines, "", note]) + "\n"


def _render_calibration(table: CalibrationTable, rows: list[dict[str, str]]) -> str:
    """A calibration table: per M and setting, rotation / translation / d34 errors as `clhbvs
    calibrate` prints them."""
    by = {(r["row"], r["col"]): r for r in rows}
    lines = [
        "| M | " + " | ".join(h for _, h, _ in table.settings) + " |",
        "|---|" + "---|" * len(table.settings),
    ]
    for m in table.poses:
        cells = []
        for key, _, _ in table.settings:
            if (str(m), key) not in by:
                raise ValueError(
                    f"{RESULTS_DIR / table.name}.csv: no calibration of M = {m}, {key!r} (run "
                    "clhbvs results --runs)"
                )
            r = by[str(m), key]
            d34 = f"{float(r['d34_mm']):+.2f}".replace("-", "−")
            cells.append(
                f"{float(r['rotation_deg']):.4f}° / {float(r['translation_mm']):.2f} mm / {d34} mm"
            )
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    sets = "; ".join(
        f"{h}: `{' '.join(f'--set {x}' for x in xs)}`" for _, h, xs in table.settings if xs
    )
    note = (
        f"*`clhbvs calibrate {table.config} --poses M` for each M (the columns' settings — "
        f"{sets}); `clhbvs results --runs` reruns them and rewrites the table.*"
    )
    return "\n".join([*lines, "", note]) + "\n"


def _footnote(table: Table | KeyedTable, what: str) -> str:
    return (
        f"*{what}. `clhbvs sweep {table.sweep}`, then `clhbvs results --sweeps-dir "
        f"runs/sweeps` (`make results` does both for every table).*"
    )


def _render_keyed(table: KeyedTable, rows: list[dict[str, str]]) -> str:
    """A keyed table: a column per key, a row per statistic over the selected runs."""
    sel = [
        r
        for r in rows
        if all(r[a] == v for a, v in table.select) and r["status"] in ("completed", "failed")
    ]
    lines = [
        f"| {len(sel)} runs | " + " | ".join(h for _, h, _ in table.keys) + " |",
        "|---|" + "---|" * len(table.keys),
    ]
    for label, metric, stat in table.rows:
        per_run = [json.loads(r[metric]) if r[metric] else {} for r in sel]
        cells = []
        for key, _, scale in table.keys:
            values = [d.get(key) for d in per_run]
            if stat == "rms":
                rms = rms_over_runs(list[float | None](values))
                cells.append("—" if rms is None else f"{rms[0]:.2f}")
            else:
                a = np.asarray([v for v in values if v is not None], float)
                cells.append(_number(float(np.median(a)) * scale, "") if len(a) else "—")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    what = f"Over the runs of {', '.join(f'{a} = {v}' for a, v in table.select)}"
    return "\n".join([*lines, "", _footnote(table, what)]) + "\n"


def render(table: AnyTable, rows: list[dict[str, str]]) -> str:
    """The table's Markdown from the sweep's rows (sweep.csv's, as text), with the command that
    regenerates it."""
    if isinstance(table, KeyedTable):
        return _render_keyed(table, rows)
    if isinstance(table, RunTable):
        return _render_run(table, rows)
    if isinstance(table, CalibrationTable):
        return _render_calibration(table, rows)
    if isinstance(table, StudyTable):
        raise TypeError(f"{table.name}: a study table is laid out from its JSON (render_study)")
    lines = [
        f"| {table.first} | runs | " + " | ".join(c.header for c in table.cols) + " |",
        "|---|---|" + "---|" * len(table.cols),
    ]

    def runs(values: tuple[str, ...], take: tuple[tuple[str, str], ...] = ()) -> list[dict]:
        want = dict(zip(table.by, values)) | dict(take)
        return [
            r
            for r in rows
            if all(r[a] == v for a, v in want.items()) and r["status"] in ("completed", "failed")
        ]

    def column(c: Col, values: tuple[str, ...], label: str) -> str:
        sel = runs(values, c.take)
        text = cell(c, [_float(r[c.metric]) for r in sel])
        if c.paren and label not in table.bare:
            if (rms := rms_over_runs([_float(r[c.paren]) for r in sel])) is not None:
                text += f" ({rms[0]:.2f})"
        return text

    for values, label in table.rows:
        sel = runs(values)
        cells = [column(c, values, label) for c in table.cols]
        lines.append(f"| {label} | {len(sel)} | " + " | ".join(cells) + " |")
    for quoted in table.quoted:
        lines.append(f"| {quoted[0]} | | " + " | ".join(quoted[1:]) + " |")
    what = (
        "Median [IQR] over the runs of a row (an efficiency: the RMS over runs of the error over "
        "its bound [95 % CI])"
    )
    lines += ["", _footnote(table, what)]
    return "\n".join(lines) + "\n"


def sweep_tables() -> list[Table | KeyedTable]:
    return [t for t in TABLES if isinstance(t, (Table, KeyedTable))]


def csv_name(table: AnyTable, root: Path = Path(".")) -> str:
    """Its CSV's name under docs/results/: a sweep's name (shared by its tables), or the run
    or calibration table's own."""
    return sweep_name(table, root) if isinstance(table, (Table, KeyedTable)) else table.name


def _write_csv(path: Path, header: list[str], rows) -> Path:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


def _calibrations(root: Path, table: CalibrationTable, poses: tuple[int, ...]) -> list[tuple]:
    from clhbvs.calibration.solve import opencv_method
    from clhbvs.config_io import load_config
    from clhbvs.setup import calibrate_lab

    out = []
    for m in poses:
        for key, _, sets in table.settings:
            cfg = load_config(root / table.config, list(sets))
            _, truth = calibrate_lab(cfg, m, opencv_method(cfg.calibration.method))
            errors = (
                truth[k] for k in ("rotation_error_deg", "translation_error_mm", "d34_error_mm")
            )
            out.append((m, key, *(repr(float(e)) for e in errors)))
    return out


def refresh_runs(root: Path, work: Path, first_row_only: bool = False) -> list[Path]:
    """Run each run table's config (in ``work``, without a recording) and each calibration
    table's calibrations (``first_row_only``: its first M's), and write their cells to
    docs/results/<name>.csv; the CSVs written."""
    from clhbvs.config_io import load_config
    from clhbvs.report import bounds
    from clhbvs.runner import run_to_dir
    from clhbvs.setup import build_setup

    written = []
    for table in TABLES:
        dest = root / RESULTS_DIR / f"{table.name}.csv"
        if isinstance(table, CalibrationTable):
            header = ["row", "col", "rotation_deg", "translation_mm", "d34_mm"]
            poses = table.poses[:1] if first_row_only else table.poses
            written.append(_write_csv(dest, header, _calibrations(root, table, poses)))
        if not isinstance(table, RunTable):
            continue
        cfg = load_config(root / table.config, list(table.sets))
        run_dir, _ = run_to_dir(cfg, build_setup(cfg), work, rerun=False)
        if table.source == "bounds":
            cells = bounds.bound_cells(str(run_dir), table.sigma_px)
        else:
            cells = bounds.nuisance_cells(str(run_dir), table.sigma_px)[0]
        values = ((r, c, "" if v is None else repr(v)) for r, c, v in cells)
        written.append(_write_csv(dest, ["row", "col", "value"], values))
    return written


def study_path(root: Path, table: StudyTable) -> Path:
    return root / RESULTS_DIR / f"{table.study}.json"


def refresh_studies(root: Path) -> list[Path]:
    """Rerun each study the study tables read (python -m clhbvs.report.visp_study …) and keep
    its JSON as docs/results/<study>.json; the files written."""
    written = []
    for table in {t.study: t for t in TABLES if isinstance(t, StudyTable)}.values():
        if table.rerun is None:
            continue  # the bench's: `make bench`, then `clhbvs results --bench`
        data = table.rerun()
        path = study_path(root, table)
        path.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
        written.append(path)
    return written


def take_bench(root: Path, bench_json: Path) -> Path:
    """A `make bench` result into docs/results/bench.json, once every speed table can be laid
    out from it (ValueError naming the file and what it lacks)."""
    try:
        data = json.loads(bench_json.read_text(encoding="utf-8"))
        for t in TABLES:
            if isinstance(t, StudyTable) and t.study == "bench":
                render_study(t, data)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{bench_json}: not a bench.json ({exc})") from None
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{bench_json}: not what `make bench` writes (no {exc})") from None
    path = root / RESULTS_DIR / "bench.json"
    path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return path


def metrics_of(sweep: str) -> list[str]:
    """The columns of a sweep's CSV the tables read."""
    cols = ["job_id", "status"]
    for t in sweep_tables():
        if t.sweep == sweep:
            cols += t.columns()
    return list(dict.fromkeys(cols))


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def refresh(sweeps_dir: Path, root: Path) -> list[Path]:
    """Copy the columns the tables read from each finished sweep's sweep.csv into
    docs/results/<name>.csv; the CSVs written."""
    written = []
    for table in {t.sweep: t for t in sweep_tables()}.values():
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
    """Every table's Markdown from the committed CSVs (ValueError naming a CSV that lacks a
    column its table reads: a sweep summarised before the column existed)."""
    out = {}
    for t in TABLES:
        if isinstance(t, StudyTable):
            out[t.name] = render_study(t, json.loads(study_path(root, t).read_text("utf-8")))
            continue
        path = root / RESULTS_DIR / f"{csv_name(t, root)}.csv"
        rows = read_rows(path)
        if isinstance(t, (Table, KeyedTable)) and rows:
            if missing := [c for c in t.columns() if c not in rows[0]]:
                raise ValueError(
                    f"{path}: no column {', '.join(missing)} for results table {t.name!r} (its "
                    f"sweep.csv is older: `clhbvs sweep {t.sweep}` on the finished sweep "
                    "rewrites it, then `clhbvs results --sweeps-dir`)"
                )
        out[t.name] = render(t, rows)
    return out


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
