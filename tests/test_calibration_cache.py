"""The procedure calibration's cache: an entry is pinned in the run that used it, verified when
read (a changed or corrupt one is made again, with a warning), and a run whose entry changed
since is not compared on another D̂_r; $CLHBVS_CACHE is checked."""

import hashlib
import json
import os

import numpy as np
import pytest
import yaml
from conftest import tiny_dict
from typer.testing import CliRunner

from clhbvs.calibration.cache import cache_dir, entry_path
from clhbvs.calibration.file import load_calibration
from clhbvs.cli import app
from clhbvs.config_io import build_config
from clhbvs.options import ConfigError
from clhbvs.recording.mcap_log import read_metadata
from clhbvs.setup import build_setup

runner = CliRunner()


def _lab(**cal):
    d = tiny_dict()
    d["duration_s"] = 2.0
    d["calibration"].update(source="procedure", poses=6, **cal)
    return d


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.system
def test_the_entry_a_run_used_is_pinned_and_a_changed_one_is_not_compared(tmp_path, monkeypatch):
    monkeypatch.setenv("CLHBVS_CACHE", str(tmp_path / "cache"))
    cfg = tmp_path / "lab.yaml"
    cfg.write_text(yaml.safe_dump(_lab()))
    res = runner.invoke(app, ["run", str(cfg), "--runs-dir", str(tmp_path / "r"), "-q"])
    assert res.exit_code == 0, res.output
    run = tmp_path / "r" / res.output.strip().splitlines()[-1].split("/")[-1]
    entry = entry_path(build_config(_lab(), "x"))
    pin = json.loads((run / "manifest.json").read_text())["calibration_cache"]
    assert pin == {"entry": str(entry.resolve()), "sha256": _sha(entry)}
    logged = json.loads(read_metadata(run / "log.mcap")["manifest"]["json"])
    assert "calibration_cache" not in logged  # a path of this machine: the log stays the same
    # the entry replaced by hand, its own sha256 made to match: a consistent but other D̂_r
    doc = yaml.safe_load(entry.read_text())
    doc["D_ref"][0][3] += 0.1
    entry.write_text(yaml.safe_dump(doc))
    entry.with_suffix(".sha256").write_text(_sha(entry) + "\n")
    res = runner.invoke(app, ["compare", str(run), "--out", str(tmp_path / "cmp")])
    assert res.exit_code == 2, res.output
    assert "has changed since" in res.output and str(entry.resolve())[:40] in res.output
    assert not (tmp_path / "cmp").exists()


def test_a_changed_or_corrupt_entry_is_made_again_with_a_warning(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CLHBVS_CACHE", str(tmp_path))
    cfg = build_config(_lab(), "x")
    D = build_setup(cfg).lab.D_ref
    entry = entry_path(cfg)
    good = entry.read_bytes()
    assert entry.with_suffix(".sha256").read_text().strip() == _sha(entry)
    for damage in (b"", good[: len(good) // 2], b"\x00\xff" * 50, good.replace(b"D_ref", b"D_rf")):
        entry.write_bytes(damage)
        capsys.readouterr()
        again = build_setup(cfg).lab.D_ref
        err = capsys.readouterr().err
        assert "made again" in err and str(entry) in err
        assert np.array_equal(again, D) and entry.read_bytes() == good  # the same procedure
    assert np.array_equal(load_calibration(entry), D)


def test_the_cache_variable_is_checked(tmp_path, monkeypatch):
    monkeypatch.setenv("CLHBVS_CACHE", "")
    with pytest.raises(ConfigError, match="CLHBVS_CACHE is set but empty"):
        cache_dir()
    (tmp_path / "f").write_text("x")
    monkeypatch.setenv("CLHBVS_CACHE", str(tmp_path / "f"))
    with pytest.raises(ConfigError, match=r"CLHBVS_CACHE=.*/f: not a directory"):
        cache_dir()


def test_a_cache_that_cannot_be_written_costs_the_cache_alone(tmp_path, monkeypatch, capsys):
    import clhbvs.calibration.cache as cache

    monkeypatch.setenv("CLHBVS_CACHE", str(tmp_path))

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(cache.Path, "mkdir", refuse)  # as a read-only directory answers
    D = build_setup(build_config(_lab(), "x")).lab.D_ref
    err = capsys.readouterr().err
    assert "cannot be kept there (Permission denied); used for this run only" in err
    assert D.shape == (3, 4) and not any(tmp_path.rglob("*.yaml"))


def test_calibration_files_get_the_configs_caps(tmp_path):
    """A calibration file is read as a config is: no FIFO or device read, 1 MiB at most, no
    alias bomb, no duplicate key resolved silently."""
    D = "D_ref: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1.8]]\n"
    cases = {
        "fifo": None,
        "big.yaml": D + "# " + "x" * (2 << 20) + "\n",
        "bomb.yaml": 'a: &a ["x","x","x","x","x","x","x","x","x","x"]\n'
        + "".join(
            f"{c}: &{c} [*{p},*{p},*{p},*{p},*{p},*{p},*{p},*{p},*{p},*{p}]\n"
            for p, c in zip("abcdefgh", "bcdefghi")
        )  # fmt: skip
        + D,
        "twice.yaml": D + D,
    }
    want = {
        "fifo": "not a regular file",
        "big.yaml": "MiB",
        "bomb.yaml": "values",
        "twice.yaml": "duplicate key 'D_ref'",
    }
    for name, text in cases.items():
        path = tmp_path / name
        if text is None:
            os.mkfifo(path)
        else:
            path.write_text(text)
        with pytest.raises(ValueError, match=want[name]) as exc:
            load_calibration(path)
        assert str(path) in str(exc.value), name
    (tmp_path / "ok.yaml").write_text(D)
    assert load_calibration(tmp_path / "ok.yaml")[2, 3] == 1.8
