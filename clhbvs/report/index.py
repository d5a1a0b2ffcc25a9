"""The runs under a directory, found, filtered and sorted by what their files say (manifest,
config, metrics): ``clhbvs runs`` and ``clhbvs compare --where``. Reads only; a damaged file
leaves its run listed with what could be read."""

from __future__ import annotations

import difflib
import json
import math
import operator
import re
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

OPS = {"!=": operator.ne, "<=": operator.le, ">=": operator.ge, "=": operator.eq,
       "<": operator.lt, ">": operator.gt}  # fmt: skip
_FILTER = re.compile(r"^\s*([\w.\-]+)\s*(!=|<=|>=|=|<|>)\s*(.*)$")
# the listing's columns: (header, key, format)
COLUMNS = (
    ("run", "run", "{}"),
    ("status", "status", "{}"),
    ("name", "name", "{}"),
    ("started (UTC)", "started", "{}"),
    ("kind", "kind", "{}"),
    ("seed", "seed", "{}"),
    ("overrides", "overrides", "{}"),
    ("‖θ̃‖/‖θ‖ %", "theta_rel_error_final", "{:.3g}", 100.0),
    ("pixel RMS", "pixel_error_rms_steady", "{:.3g}", 1.0),
    ("max |ẑ−z| mm", "depth_estimation_error_max_steady_m", "{:.3g}", 1e3),
    ("tags", "tags", "{}"),
)


class QueryError(ValueError):
    """A filter or sort key that names nothing a run has (the message says what does)."""


@dataclass
class Entry:
    path: Path
    manifest: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)

    def value(self, key: str) -> Any:
        """The run's value of ``key``: run, started, kind, tags, a manifest field, a metric, or
        a dotted config path (``estimator.kappa``); None where the run has none."""
        if key == "run":
            return self.path.name
        if key == "started":
            s = self.manifest.get("started_utc")
            return s[:16].replace("T", " ") if isinstance(s, str) else None
        if key == "kind":
            return _dig(self.config, "estimator.kind") or "composite"
        if key in ("tags", "tag"):
            return list(self.manifest.get("tags") or [])
        if key == "overrides":
            return " ".join(self.manifest.get("overrides") or [])
        for source in (self.manifest, self.metrics):
            if key in source and not isinstance(source[key], dict):
                return source[key]
        return _dig(self.config, key)


def _dig(tree: Any, dotted: str) -> Any:
    node = tree
    for part in dotted.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return None
    return node


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _read_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, yaml.YAMLError):
        return {}
    return data if isinstance(data, dict) else {}


def find_runs(root: Path, sweeps: bool = False) -> list[Entry]:
    """Every run directory directly under ``root`` (and with ``sweeps`` every job of the sweeps
    under root/sweeps/), read."""
    dirs = [d for d in sorted(root.iterdir()) if (d / "manifest.json").is_file()]
    if sweeps:  # the sweeps under root, or root's own jobs when it is a sweep's directory
        found = [*root.glob("sweeps/*/jobs/*/manifest.json"), *root.glob("jobs/*/manifest.json")]
        dirs += sorted(d.parent for d in found)
    return [
        Entry(
            d,
            _read_json(d / "manifest.json"),
            _read_yaml(d / "config.yaml"),
            _read_json(d / "metrics.json"),
        )
        for d in dirs
    ]


def _keys(entries: list[Entry]) -> set[str]:
    def flat(tree: Any, prefix: str = "") -> set[str]:
        if not isinstance(tree, dict):
            return {prefix[:-1]}
        out: set[str] = set()
        for k, v in tree.items():
            out |= flat(v, f"{prefix}{k}.")
        return out

    keys = {"run", "started", "kind", "tag", "overrides"}
    for e in entries:
        keys |= {k for k, v in {**e.manifest, **e.metrics}.items() if not isinstance(v, dict)}
        keys |= flat(e.config)
    return keys


def _unknown(key: str, entries: list[Entry]) -> QueryError:
    keys = _keys(entries)
    close = difflib.get_close_matches(key, sorted(keys - {key}), n=3, cutoff=0.6)
    hint = f"; did you mean {' or '.join(close)}?" if close else ""
    return QueryError(f"{key!r}: no run here has it{hint}")


def _number(text: str) -> float | None:
    try:
        return float(text)
    except (TypeError, ValueError):
        return None


def matches(entry: Entry, key: str, op: str, want: str) -> bool:
    have = entry.value(key)
    if key == "tag":
        return (want in have) == (op == "=")
    if have is None:
        return op == "!="
    a, b = _number(have) if not isinstance(have, bool) else None, _number(want)
    if a is not None and b is not None:
        return bool(OPS[op](a, b))
    if op in ("=", "!="):
        return OPS[op](str(have).lower() if isinstance(have, bool) else str(have), want)
    return False


def parse_filter(text: str) -> tuple[str, str, str]:
    m = _FILTER.match(text)
    if not m:
        raise QueryError(f"--where {text!r}: write KEY=VALUE (or !=, <, <=, >, >=)")
    key, op, want = m.groups()
    if op not in ("=", "!=") and _number(want) is None:
        raise QueryError(f"--where {text!r}: {op} needs a number")
    return key, op, want.strip()


def select(entries: list[Entry], where: list[str], sort: str | None = None) -> list[Entry]:
    """The entries that match every filter, sorted by ``sort`` (a key; ``-key`` descending;
    runs without it last), else by start time."""
    for text in where:
        key, op, want = parse_filter(text)
        if entries and key != "tag" and all(e.value(key) is None for e in entries):
            raise _unknown(key, entries)
        entries = [e for e in entries if matches(e, key, op, want)]
    key = (sort or "started").lstrip("-")
    if sort and entries and all(e.value(key) is None for e in entries):  # (not the default's)
        raise _unknown(key, entries)

    def order(e: Entry) -> tuple[float, str]:
        v: Any = e.manifest.get("started_utc") if key == "started" else e.value(key)  # to the µs
        n = _number(v) if not isinstance(v, bool | list) else None
        return (n if n is not None else math.inf, str(v))

    have = [e for e in entries if e.value(key) is not None]
    return sorted(have, key=order, reverse=(sort or "").startswith("-")) + [
        e for e in entries if e.value(key) is None
    ]


def _cell(entry: Entry, col: tuple) -> str:
    v = entry.value(col[1])
    if v is None or v == "" or v == []:
        return "—" if col[1] not in ("overrides", "tags") else ""
    if isinstance(v, list):
        return ",".join(map(str, v))
    if len(col) == 4 and isinstance(v, int | float):
        return col[2].format(col[3] * v)
    return str(v)


def table(entries: list[Entry]) -> str:
    """The listing as aligned text columns, a run a line."""
    rows = [[c[0] for c in COLUMNS]] + [[_cell(e, c) for c in COLUMNS] for e in entries]
    widths = [max(_width(r[i]) for r in rows) for i in range(len(COLUMNS))]
    return "\n".join(
        "  ".join(c + " " * (w - _width(c)) for c, w in zip(r, widths)).rstrip() for r in rows
    )


def _width(text: str) -> int:
    """Columns the text takes on a terminal: combining marks (θ̃'s tilde) take none."""
    return sum(not unicodedata.combining(ch) for ch in text)


def as_json(entries: list[Entry]) -> list[dict]:
    return [{"run": str(e.path), **{c[1]: e.value(c[1]) for c in COLUMNS[1:]}} for e in entries]
