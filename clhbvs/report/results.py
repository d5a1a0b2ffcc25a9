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
from pathlib import Path

import numpy as np

from clhbvs.report.efficiency import rms_over_runs
from clhbvs.report.results_tables import TABLES, Col, Table

__all__ = ["TABLES", "Col", "Table", "cell", "render", "rewrite", "refresh"]

RESULTS_DIR = Path("docs") / "results"
DOCS = ("README.md", "docs")  # where tables may live: a file, or every .md in a folder
BEGIN, END = "<!-- results:{} -->\n", "<!-- results:end -->"
_UNITS = {"%": (100.0, " %"), "mm": (1e3, " mm"), "px": (1.0, " px"), "rad": (1.0, " rad")}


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


def render(table: Table, rows: list[dict[str, str]]) -> str:
    """The table's Markdown from the sweep's rows (sweep.csv's, as text), with the command that
    regenerates it."""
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
            cols += [*t.by, *(a for c in t.cols for a, _ in c.take)]
            cols += [m for c in t.cols for m in (c.metric, c.paren) if m]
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
