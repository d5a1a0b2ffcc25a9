"""recording.rrd written by a process of its own (recording/rerun_child.py): a failing recorder
costs the recording alone; a killed run still leaves a complete recording and no process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from clhbvs import runner
from clhbvs.config_io import load_config
from clhbvs.recording.mcap_log import read_log
from clhbvs.setup import build_setup

ROOT = Path(__file__).resolve().parent.parent
RERUN = str(Path(sys.executable).with_name("rerun"))
pytestmark = pytest.mark.system


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:  # field 4: the parent's pid
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_a_recorder_that_fails_costs_the_recording_alone(tmp_path, monkeypatch, capsys):
    cfg = load_config(ROOT / "configs" / "paper.yaml", ["duration_s=2.0"])
    monkeypatch.setattr(runner, "RRD_NAME", "no-such-folder/recording.rrd")  # it cannot write
    run_dir, metrics = runner.run_to_dir(cfg, build_setup(cfg), tmp_path)
    assert metrics["status"] == "completed"
    assert json.loads((run_dir / "metrics.json").read_text())["status"] == "completed"
    assert len(read_log(run_dir / "log.mcap")["/clhbvs/tick"]["t"]) == 61
    err = capsys.readouterr().err
    assert f"warning: {run_dir / 'no-such-folder/recording.rrd'}: the recorder failed" in err
    assert "No such file or directory" in err


def test_a_killed_run_leaves_a_complete_recording_and_no_process(tmp_path):
    cmd = [sys.executable, "-m", "clhbvs.cli", "run", str(ROOT / "configs" / "paper.yaml")]
    cmd += ["--runs-dir", str(tmp_path), "-q", "--set", "duration_s=60.0"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    child = None
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            logs = list(tmp_path.glob("*/log.mcap"))
            kids = _children(proc.pid)
            if kids and logs and logs[0].stat().st_size > 200_000:  # a few simulated seconds
                child = kids[0]
                break
            time.sleep(0.05)
        assert child is not None and proc.poll() is None, "the run ended before it was killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        while time.monotonic() < deadline and _alive(child):  # it ends the file, then exits
            time.sleep(0.05)
        assert not _alive(child)
    finally:
        for pid in [proc.pid, *([child] if child else [])]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait()
    (rrd,) = tmp_path.glob("*/recording.rrd")
    res = subprocess.run([RERUN, "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    # the plots, which the recorder sends as columns at its end, are in it
    shown = subprocess.run([RERUN, "rrd", "print", str(rrd)], capture_output=True, text=True)
    assert "/plots/pixels/u" in shown.stdout and "/world/tag" in shown.stdout
