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


def test_the_child_reads_from_the_log_the_rows_the_run_would_give_it(tmp_path):
    from clhbvs.experiment import run_experiment
    from clhbvs.recording.mcap_log import McapLog
    from clhbvs.recording.records import Event, Image, Transforms
    from clhbvs.recording.rerun_child import _Decoder
    from clhbvs.recording.rerun_rows import row_of
    from clhbvs.recording.sink import FanOut, MemorySink

    cfg = load_config(ROOT / "configs" / "leave-view.yaml", ["duration_s=12.0"])  # has events
    teed: list = []
    memory = MemorySink()
    log = McapLog(tmp_path / "log.mcap", "test", tee=teed.extend)
    sink = FanOut([log, memory])
    run_experiment(cfg, sink, build_setup(cfg))
    sink.close()
    decoder = _Decoder()
    decoded = [r for m in teed if (r := decoder.row(*m)) is not None]
    expected = [r for rec in memory.records if (r := row_of(rec)) is not None]
    assert len(decoded) == len(expected) > 3 * 361
    assert sum(1 for r in expected if r[0] == "record" and isinstance(r[1], Event)) >= 2
    for got, want in zip(decoded, expected):
        assert got[0] == want[0]
        if want[0] == "tf":  # its time from the log's nanoseconds
            assert got[1] == pytest.approx(want[1], abs=1e-9) and got[2] == tuple(
                (c, tuple(p), tuple(q)) for c, p, q in want[2]
            )
        elif isinstance(want[1], Image):  # its time too from the log's nanoseconds
            assert (got[1].data, got[1].fmt) == (want[1].data, want[1].fmt)
            assert got[1].t == pytest.approx(want[1].t, abs=1e-9)
        else:
            assert got[1] == want[1]  # exact: the same doubles, the same event
    assert any(isinstance(r, Transforms) for r in memory.records)


def test_a_live_view_that_is_not_there_is_refused_before_the_run(tmp_path):
    """--live-connect to a port nobody listens on: the run hung for ever after its last tick,
    deaf to SIGTERM. Now nothing is started: exit 2 naming the address."""
    import socket

    with socket.socket() as s:  # a port that was free a moment ago, and nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    cmd = [sys.executable, "-m", "clhbvs.cli", "run", str(ROOT / "configs" / "paper.yaml")]
    cmd += ["--runs-dir", str(tmp_path / "runs"), "-q", "--live-connect", url]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    assert f"--live-connect {url}: nothing listens at 127.0.0.1:{port}" in res.stderr
    assert not (tmp_path / "runs").exists()
