"""A run directory has an owner: the run for its whole life, and salvage, metrics and plot while
they write; the others refuse (exit 2, naming the holder) and nothing is written through a
symbolic link planted in the directory."""

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import tiny_dict
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.ownership import RunInUse, own_run, owner

runner = CliRunner()


def test_one_owner_at_a_time_and_none_left_behind(tmp_path):
    with own_run(tmp_path, "the first"):
        assert "pid" in owner(tmp_path)  # this process, through another open of the directory
        with pytest.raises(RunInUse, match=r"in use by pid \d+: .*; run the second again"):
            with own_run(tmp_path, "the second"):
                pass
    assert owner(tmp_path) == ""
    assert list(tmp_path.iterdir()) == []  # no lock file: the directory itself is locked


@pytest.mark.system
def test_a_running_run_is_refused_by_salvage_metrics_plot_and_compare(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(tiny_dict()))
    runs = tmp_path / "runs"
    exe = str(Path(sys.executable).with_name("clhbvs"))
    proc = subprocess.Popen(
        [exe, "run", str(cfg), "--runs-dir", str(runs), "-q", "--no-rerun", "--realtime"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        for _ in range(600):  # the directory and its first flushed second (realtime: 6 s)
            found = list(runs.glob("*/log.mcap")) if runs.is_dir() else []
            if found and found[0].stat().st_size > 20_000:
                break
            time.sleep(0.05)
        (log,) = found
        run = log.parent
        for args in (["salvage"], ["metrics"], ["plot", "--workers", "1"], ["compare"]):
            res = runner.invoke(app, [*args, str(run)])
            assert res.exit_code == 2, (args, res.output)
            assert f"in use by pid {proc.pid}" in res.output, (args, res.output)
    finally:
        out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["status"] == "completed"  # and its log is whole, nothing salvaged
    assert sorted(p.name for p in run.iterdir()) == [
        "config.yaml", "log.mcap", "manifest.json", "metrics.json"
    ]  # fmt: skip
    res = runner.invoke(app, ["metrics", str(run)])  # free once the run has ended
    assert res.exit_code == 0, res.output


def _short_run(tmp_path) -> Path:
    """A finished 2-s run directory (no recording)."""
    cfg = tmp_path / "tiny.yaml"
    d = tiny_dict()
    d["duration_s"] = 2.0
    cfg.write_text(yaml.safe_dump(d))
    args = ["run", str(cfg), "--runs-dir", str(tmp_path / "r"), "-q", "--no-rerun"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    return Path(res.output.strip().splitlines()[-1])


@pytest.mark.system
def test_nothing_is_written_through_a_link_planted_in_a_run(tmp_path):
    b = _short_run(tmp_path)
    a = tmp_path / "a"
    shutil.copytree(b, a)
    data = (a / "log.mcap").read_bytes()
    (a / "log.mcap").write_bytes(data[: len(data) // 2])  # cut: read through a salvaged copy
    (a / "log.salvaged.mcap").symlink_to(b / "log.mcap")
    before = (b / "log.mcap").read_bytes()
    res = runner.invoke(app, ["metrics", str(a)])
    assert res.exit_code == 0, res.output
    assert (b / "log.mcap").read_bytes() == before  # B's log is not overwritten
    assert not (a / "log.salvaged.mcap").is_symlink()  # the link was replaced by the copy
    (a / "figures").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    res = runner.invoke(app, ["plot", str(a), "--workers", "1"])
    assert res.exit_code == 2 and "figures: a symbolic link" in res.output
    assert not (tmp_path / "elsewhere").exists()


@pytest.mark.system
def test_a_disk_that_fills_while_a_log_is_salvaged_for_reading_leaves_no_partial_copy(
    tmp_path, monkeypatch
):
    import clhbvs.report.rundata as rundata
    from clhbvs.rundir import RunDirError

    run = _short_run(tmp_path)
    data = (run / "log.mcap").read_bytes()
    (run / "log.mcap").write_bytes(data[: len(data) // 2])

    def fills(src, dst):
        Path(dst).write_bytes(b"MCAP")  # what was written before the disk filled
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rundata, "salvage", fills)
    with pytest.raises(RunDirError, match="No space left on device"):
        rundata.load_run(run)
    assert not [p.name for p in run.iterdir() if "salvaged" in p.name]  # nor its temp file


def test_a_damaged_run_that_cannot_be_written_is_read_through_a_private_copy(tmp_path, monkeypatch):
    """metrics/plot of a damaged run in a read-only place said "nothing could be salvaged":
    the copy they salvage to read it could not be written there. Now a private copy is read
    (not kept), the same data as the copy made beside the log."""
    import errno

    import clhbvs.report.rundata as rundata

    run = _short_run(tmp_path)
    data = (run / "log.mcap").read_bytes()
    (run / "log.mcap").write_bytes(data[: len(data) // 2])
    real = rundata.salvage

    def read_only(src, dst):
        if Path(dst).parent == run:
            raise OSError(errno.EROFS, "Read-only file system", str(dst))
        return real(src, dst)

    monkeypatch.setattr(rundata, "salvage", read_only)
    private = rundata.load_run(run)
    assert "read through a private salvaged copy" in private.notes[0]
    assert "Read-only file system" in private.notes[0]
    assert not [p.name for p in run.iterdir() if "salvaged" in p.name]
    monkeypatch.setattr(rundata, "salvage", real)
    beside = rundata.load_run(run)
    assert (run / "log.salvaged.mcap").is_file() and len(private.t) == len(beside.t) > 0
    assert all(np.array_equal(private.tick[k], beside.tick[k]) for k in beside.tick)
