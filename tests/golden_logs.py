"""Golden logs for refactors: run the paper experiment and eight cases that cover every code path
of the loop, and compare the logs of two code versions record by record.

    python tests/golden_logs.py record OUT_DIR [--set PATH=VALUE …] [CASE …]
    python tests/golden_logs.py compare OLD_DIR NEW_DIR

Run each version from a copy without .git (``git archive``), so that the manifest in both logs
holds the same git fields (none). ``--set`` adds overrides to every case (the fields that keep
an old behaviour where a new default changed it). ``compare`` reports the log bytes, every
message, every metadata record and, where the resolved config text differs, the lines that
differ.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CASES: dict[str, tuple[str, list[str]]] = {
    "paper": ("paper.yaml", []),
    "lab": ("lab.yaml", []),
    "information": ("information.yaml", []),
    "camera-bump": ("camera-bump.yaml", []),
    "late-excitation": ("late-excitation.yaml", []),
    "leave-view": ("leave-view.yaml", []),
    "fixed": ("paper.yaml", ["estimator.kind=fixed"]),
    "gradient-truth": (
        "paper.yaml",
        [
            "estimator.kind=gradient",
            "estimator.gamma=50.0",
            "estimator.d34=truth",
            "trajectory.desired_through=truth",
        ],
    ),
    "lab-filtered": (
        "lab.yaml",
        [
            "duration_s=20.0",
            "estimator.kind=ml",
            "controller.feature_filter_s=3.0",
            "controller.feature_filter_from=start",
        ],
    ),
    "lab-bundle": ("lab.yaml", ["duration_s=20.0", "estimator.kind=bundle"]),
    "lab-rendered": (
        "lab.yaml",
        [
            "duration_s=10.0",
            "camera.model=rendered",
            "camera.sensor.exposure_s=0.008",
            "camera.sensor.jpeg_quality=90",
        ],
    ),
}


def record(out: Path, only: list[str] | None = None, extra: list[str] | None = None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, (config, sets) in CASES.items():
        if only and name not in only:
            continue
        runs = out / name
        args = [sys.executable, "-c", "from clhbvs.cli import app; app()", "run"]
        args += [str(ROOT / "configs" / config), "--runs-dir", str(runs), "-q", "--no-rerun"]
        for s in [*sets, *(extra or [])]:
            args += ["--set", s]
        res = subprocess.run(args, capture_output=True, text=True, cwd=out)
        if res.returncode != 0:
            raise SystemExit(f"{name}: exit {res.returncode}\n{res.stderr}")
        run_dir = Path(res.stdout.strip().splitlines()[-1])
        (out / f"{name}.path").write_text(str(run_dir))
        print(f"{name}: {run_dir}", flush=True)


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _summary(run_dir: Path) -> dict:
    from mcap.reader import make_reader

    log = run_dir / "log.mcap"
    out = {"bytes": _digest(log.read_bytes()), "metadata": {}, "config": ""}
    messages = hashlib.sha256()
    n = 0
    with open(log, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            messages.update(channel.topic.encode() + b"\0")
            messages.update(message.log_time.to_bytes(8, "little"))
            messages.update(message.data)
            n += 1
        for m in reader.iter_metadata():
            if m.name == "config":
                out["config"] = m.metadata["yaml"]
            out["metadata"][m.name] = _digest(json.dumps(m.metadata, sort_keys=True).encode())
    out["messages"] = f"{n} messages {messages.hexdigest()[:16]}"
    return out


def compare(old: Path, new: Path) -> int:
    bad = 0
    for name in CASES:
        a_path, b_path = old / f"{name}.path", new / f"{name}.path"
        if not (a_path.is_file() and b_path.is_file()):
            print(f"{name}: missing in {'old' if not a_path.is_file() else 'new'}")
            continue
        a, b = _summary(Path(a_path.read_text())), _summary(Path(b_path.read_text()))
        same = [k for k in ("bytes", "messages") if a[k] == b[k]]
        meta = sorted(k for k in a["metadata"] if a["metadata"][k] != b["metadata"].get(k))
        status = (
            "identical bytes"
            if "bytes" in same
            else ("identical messages" if "messages" in same else "MESSAGES DIFFER")
        )
        print(f"{name}: {status}; {a['messages']}; metadata differing: {meta or 'none'}")
        if "messages" not in same:
            bad += 1
        if a["config"] != b["config"]:
            diff = difflib.unified_diff(
                a["config"].splitlines(), b["config"].splitlines(), "old", "new", lineterm="", n=0
            )
            print("  config: " + "\n  config: ".join(list(diff)[2:]))
    return 1 if bad else 0


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "record":
        rest, sets, cases = sys.argv[3:], [], []
        while rest:
            a = rest.pop(0)
            (sets.append(rest.pop(0)) if a == "--set" else cases.append(a))
        record(Path(sys.argv[2]).resolve(), cases or None, sets)
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        raise SystemExit(compare(Path(sys.argv[2]), Path(sys.argv[3])))
    else:
        raise SystemExit(__doc__)
