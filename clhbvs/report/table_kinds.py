"""The kinds of generated results table: a sweep's (a row per value of its axes, a column per
metric and statistic), a sweep's keyed by parameter (a column per learnt nuisance) and a run's
(cells computed from one run's log). results_tables.py lists the docs' tables; results.py
renders them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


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
    # the runs of another row of the same sweep: (axis, value) replacing the row's own values
    # (a baseline's column beside a method's: ("estimator.kind", "fixed"))
    take: tuple[tuple[str, str], ...] = ()
    paren: str = ""  # a second metric (an efficiency), its RMS over the same runs in parentheses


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
    bare: tuple[str, ...] = ()  # rows (by label) whose cells leave out ``paren`` (no bound applies)

    def columns(self) -> list[str]:
        """The columns of the sweep's CSV the table reads."""
        cols = [*self.by, *(a for c in self.cols for a, _ in c.take)]
        return cols + [m for c in self.cols for m in (c.metric, c.paren) if m]


@dataclass(frozen=True)
class KeyedTable:
    """A table of one group of runs whose columns are the keys of per-parameter metrics (a
    JSON object a run: metrics.json's ``nuisance_bound_std``, one learnt nuisance a key) and
    whose rows are statistics over the runs: ``median`` of a value, or ``rms`` over runs of an
    error-over-bound ratio."""

    name: str
    sweep: str
    select: tuple[tuple[str, str], ...]  # the runs: (axis, value) of sweep.csv
    keys: tuple[tuple[str, str, float], ...]  # (key, header, scale: 1e3 for rad → mrad)
    rows: tuple[tuple[str, str, str], ...]  # (label, metric, stat: median | rms)
    needs: str = ""

    def columns(self) -> list[str]:
        return [a for a, _ in self.select] + [m for _, m, _ in self.rows]


@dataclass(frozen=True)
class RunTable:
    """A table of one run's numbers: ``config`` (with ``sets``) is run and ``source``, a function
    of clhbvs.report.bounds, computes (row, column, value) cells from its log at ``sigma_px``;
    the cells are kept as docs/results/<name>.csv."""

    name: str
    config: str  # from the repository's root
    sets: tuple[str, ...]
    source: str  # "bounds" (bound_cells) | "nuisance-bounds" (nuisance_cells)
    sigma_px: float
    first: str  # the first column's header
    rows: tuple[tuple[str, str], ...]  # (row key of the cells, label)
    cols: tuple[tuple[str, str, str], ...]  # (column key, header, unit: % | mm)
    needs: str = ""

    def command(self) -> str:
        """What measures it, as a user types it."""
        sets = "".join(f" --set {s}" for s in self.sets)
        sigma = "" if self.source == "bounds" else f" {self.sigma_px:g}"
        return (
            f"clhbvs run {self.config}{sets}`, then `python -m clhbvs.report.bounds RUN_DIR{sigma}"
        )


@dataclass(frozen=True)
class CalibrationTable:
    """`clhbvs calibrate CONFIG --poses M --set …` for each M (a row) and setting (a column):
    the calibration's errors against the simulator's truth — rotation / translation of
    T_cam_base / d34 — kept as docs/results/<name>.csv."""

    name: str
    config: str  # from the repository's root
    poses: tuple[int, ...]
    settings: tuple[tuple[str, str, tuple[str, ...]], ...]  # (column key, header, --set's)
    needs: str = ""


@dataclass(frozen=True)
class StudyTable:
    """A table of a study's JSON output, kept as docs/results/<study>.json: ``command`` makes
    it (from the repository's root), ``layout`` lays it out, ``note`` says under it what
    regenerates it; ``rerun`` makes the JSON again for `clhbvs results --studies` (None: a
    study that command does not rerun, `make bench`'s)."""

    name: str
    study: str  # the JSON's name under docs/results/
    command: str
    layout: Callable[[dict], list[str]]
    note: Callable[[dict], str]
    rerun: Callable[[], dict] | None = None
    needs: str = ""  # what the command needs installed (`clhbvs results --studies` checks)


AnyTable = Table | KeyedTable | RunTable | CalibrationTable | StudyTable
