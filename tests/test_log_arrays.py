"""The fast reader of a log's own channels gives the mcap library's arrays to the bit
(recording/log_arrays.py), and leaves what it does not expect to the library."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.stream_reader import CRCValidationError

from clhbvs.recording import mcap_log
from clhbvs.recording.log_arrays import read_arrays
from clhbvs.recording.mcap_log import McapLog, read_log
from clhbvs.recording.records import GroundTruth, TickRecord
from clhbvs.recording.schema import TICK_FIELDS, TOPICS, TRUTH_FIELDS


def _library(path, only=None):
    fast = mcap_log.read_arrays
    mcap_log.read_arrays = lambda *a: None  # the library's path alone
    try:
        return read_log(path, only)
    finally:
        mcap_log.read_arrays = fast


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        a[t].keys() == b[t].keys()
        and all(
            a[t][k].shape == b[t][k].shape and a[t][k].tobytes() == b[t][k].tobytes() for k in a[t]
        )
        for t in a
    )


def _value(rng, n: int):
    """Numbers with the awkward ones proto3 treats apart: 0.0 (left out), −0.0 (kept), NaN."""
    pool = [0.0, -0.0, float("nan"), 1e-300, -3.5]
    draw = lambda: pool[rng.integers(len(pool))] if rng.random() < 0.3 else float(rng.normal())  # noqa: E731
    return [draw() for _ in range(n)] if n else draw()


def _write(path, ticks: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    log = McapLog(path, "test", plots=False)
    for k in range(ticks):
        t = k / 30
        tick = {f: _value(rng, n) for f, (n, _) in TICK_FIELDS.items()}
        truth = {f: _value(rng, n) for f, (n, _) in TRUTH_FIELDS.items()}
        tick["t"] = truth["t"] = t
        log.write(TickRecord(**tick))
        log.write(GroundTruth(**truth))
        log.end_tick(t)
    log.close()


def test_the_fast_reader_gives_the_librarys_arrays(tmp_path):
    path = tmp_path / "log.mcap"
    _write(path, 400, 0)  # many layouts: every field zero in some messages
    fast = read_log(path)
    assert _same(fast, _library(path))
    assert read_arrays(path, TOPICS) is not None  # it was the fast path that read it
    tick = fast["/clhbvs/tick"]
    assert np.isnan(tick["q"]).any() and np.signbit(tick["q"][tick["q"] == 0]).any()
    only = {"/clhbvs/tick": ["t", "p"], "/clhbvs/ground_truth": ["z"]}
    assert _same(read_log(path, only), _library(path, only))


@pytest.mark.system
def test_a_run_log_reads_the_same_both_ways(tmp_path):
    from clhbvs.config_io import load_config
    from clhbvs.runner import run_to_dir
    from clhbvs.setup import build_setup

    root = Path(__file__).resolve().parent.parent
    cfg = load_config(root / "configs" / "leave-view.yaml", ["duration_s=15.0"])  # lost target
    run_dir, _ = run_to_dir(cfg, build_setup(cfg), tmp_path, rerun=False)
    path = run_dir / "log.mcap"
    assert read_arrays(path, TOPICS) is not None
    assert _same(read_log(path), _library(path))


@pytest.mark.parametrize("cut", [0.5, 0.97])
def test_a_damaged_log_is_left_to_the_library(tmp_path, cut):
    path = tmp_path / "log.mcap"
    _write(path, 200, 1)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * cut)])  # no summary: the library decides
    assert read_arrays(path, TOPICS) is None
    flipped = tmp_path / "flipped.mcap"
    at = len(data) // 3  # inside a chunk's compressed records
    flipped.write_bytes(data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1 :])
    assert read_arrays(flipped, TOPICS) is None
    with pytest.raises(CRCValidationError):  # the library refuses it, as before
        read_log(flipped)
