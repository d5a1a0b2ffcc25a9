"""What each sweep behind the results tables costs: its wall time (every invocation added up,
resumes included, from its wall.json), kept as docs/results/sweep-costs.json and laid out as
a table (docs/usage.md), so that `make results`'s length is known before it is started.

The JSON: ``{"sweeps": {name: entry}}`` in the order `make results` runs them, an entry
``{"file": sweep file}`` for a sweep not timed, else also ``jobs``, ``workers``,
``invocations``, ``wall_s``, ``measured`` (the last invocation's date) and ``machine``.
"""

from __future__ import annotations

import json
from pathlib import Path

from clhbvs.report.table_kinds import StudyTable

STUDY = "sweep-costs"  # docs/results/sweep-costs.json


def hms(seconds: float) -> str:
    """``12m05s``, ``1h02m03s``."""
    m, s = divmod(int(round(seconds)), 60)
    return f"{m // 60}h{m % 60:02d}m{s:02d}s" if m >= 60 else f"{m}m{s:02d}s"


def entry(file: str, rows: int, walls: list[dict]) -> dict:
    """The entry of a finished sweep of ``rows`` jobs whose invocations ``walls`` (wall.json's)
    ran them all, else only its file (not timed: some of its jobs ran untimed)."""
    if not walls or sum(int(w.get("jobs_run", 0)) for w in walls) < rows:
        return {"file": file}
    machines = dict.fromkeys(str(w["machine"]) for w in walls if w.get("machine"))
    return {
        "file": file,
        "jobs": rows,
        "workers": max(int(w.get("workers", 1)) for w in walls),
        "invocations": len(walls),
        "wall_s": round(sum(float(w["wall_s"]) for w in walls), 3),
        "measured": str(walls[-1].get("started_utc", ""))[:10],
        "machine": "; ".join(machines),  # '' where wall.json did not record it
    }


def merged(old: dict, new: dict[str, dict], order: list[str]) -> dict:
    """``old``'s entries updated by the timed ones of ``new`` (an untimed one keeps the old
    time), in ``order``; sweeps no longer in ``order`` dropped."""
    before = old.get("sweeps", {})
    out = {}
    for name in order:
        fresh = new.get(name, {})
        out[name] = fresh if "wall_s" in fresh else before.get(name, fresh)
    return {"sweeps": out}


def write(path: Path, data: dict) -> bool:
    """Write ``data`` to ``path`` if it differs from what is there; whether it did."""
    text = json.dumps(data, indent=1, ensure_ascii=False) + "\n"
    if path.is_file() and path.read_text(encoding="utf-8") == text:
        return False
    path.write_text(text, encoding="utf-8")
    return True


def _layout(data: dict) -> list[str]:
    lines = [
        "| sweep | jobs | wall time (workers) | a job, one worker | measured on |",
        "|---|---|---|---|---|",
    ]
    timed, total, jobs = 0, 0.0, 0
    sweeps = data["sweeps"]
    for e in sweeps.values():
        if "wall_s" not in e:
            lines.append(f"| `{e['file']}` | | not timed yet | | |")
            continue
        timed, total, jobs = timed + 1, total + e["wall_s"], jobs + e["jobs"]
        per_job = e["wall_s"] * e["workers"] / e["jobs"]
        lines.append(
            f"| `{e['file']}` | {e['jobs']} | {hms(e['wall_s'])} ({e['workers']}) | "
            f"{per_job:.1f} s | {', '.join(x for x in (e['measured'], e['machine']) if x)} |"
        )
    what = f"all {len(sweeps)}" if timed == len(sweeps) else f"{timed} of {len(sweeps)} timed"
    lines.append(f"| **{what}** | {jobs} | **{hms(total)}** | | |")
    return lines


def _note(data: dict) -> str:
    return (
        "*Each sweep's wall time is its wall.json's (every invocation added up, resumes "
        "included), taken in by `clhbvs results --sweeps-dir runs/sweeps`, which `make results` "
        "runs after the sweeps; a sweep is timed once all its jobs ran in timed invocations. "
        "Rows measured on different days or machines add up only roughly: a 2-core machine's "
        "speed varies by up to 3× from one hour to the next.*"
    )


COST_TABLES = (StudyTable("sweep-costs", STUDY, "make results", _layout, _note),)
