"""One contract for every sink: the records of a real run replayed into each of them."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import tiny_dict

from clhbvs.config_io import build_config
from clhbvs.experiment import run_experiment
from clhbvs.recording import topics
from clhbvs.recording.mcap_log import McapLog, read_events, read_images, read_log
from clhbvs.recording.records import Event, GroundTruth, Image, TickRecord
from clhbvs.recording.rerun_log import RerunRecorder
from clhbvs.recording.schema import TICK_FIELDS, TRUTH_FIELDS
from clhbvs.recording.sink import FanOut, Forward, MemorySink, Sink
from clhbvs.setup import build_setup


@pytest.fixture(scope="module")
def recorded():
    """A 2-s rendered run with a bump (images, events, transforms), captured in memory."""
    d = tiny_dict()
    d["duration_s"] = 2.0
    d["camera"].update(model="rendered", log_images_every=4, bump={"t_s": 1.0})
    cfg = build_config(d, "sinks")
    setup = build_setup(cfg)
    mem = MemorySink()
    run_experiment(cfg, mem, setup)
    return cfg, setup, mem


def replay(mem: MemorySink, sink: Sink) -> None:
    """The records in their order, with end_tick after each ground truth (as the loop does)."""
    for r in mem.records:
        sink.write(r)
        if isinstance(r, GroundTruth):
            sink.end_tick(r.t)
    sink.close()


def test_memory_sink_sees_every_kind(recorded):
    _, _, mem = recorded
    kinds = {type(r).__name__ for r in mem.records}
    assert kinds == {"CameraInfo", "Transforms", "Image", "TickRecord", "GroundTruth", "Event"}
    assert mem.closed is False and len(mem.ticks_ended) == len(mem.of(TickRecord)) == 61


def test_mcap_log_keeps_every_record(recorded, tmp_path):
    _, _, mem = recorded
    path = tmp_path / "log.mcap"
    replay(mem, McapLog(path, "test"))
    log = read_log(path)
    for kind, topic, fields in (
        (TickRecord, topics.TICK, TICK_FIELDS),
        (GroundTruth, topics.GROUND_TRUTH, TRUTH_FIELDS),
    ):
        recs = mem.of(kind)
        for name in fields:
            expect = np.array([getattr(r, name) for r in recs], float)
            assert np.array_equal(log[topic][name], expect), name  # doubles, exactly
    assert read_events(path) == [vars(e) for e in mem.of(Event)]
    images = read_images(path)
    assert [(round(t, 9), b) for t, b in images] == [(round(i.t, 9), i.data) for i in mem.of(Image)]


def test_rerun_recorder_takes_every_record(recorded, tmp_path):
    cfg, setup, mem = recorded
    path = tmp_path / "rec.rrd"
    rec = RerunRecorder(path, cfg, setup, "test")
    replay(mem, rec)
    assert len(rec.t) == len(mem.of(TickRecord)) and path.stat().st_size > 10_000
    assert rec.tf["tag"][0][0] == 0.0 and len(rec.tf["tag"]) == len(rec.t)


def test_forward_passes_everything_once_in_order(recorded):
    _, _, mem = recorded
    a, b = MemorySink(), MemorySink()

    class Counting(Forward):  # overrides the one hook, as the bench's timing sink does
        calls = 0

        def forward(self, method):
            Counting.calls += 1
            super().forward(method)

    replay(mem, Counting(FanOut([a, b])))
    assert a.records == b.records == mem.records
    assert a.ticks_ended == mem.ticks_ended and a.closed and b.closed
    assert Counting.calls == len(mem.records) + len(mem.ticks_ended) + 1


def test_base_sink_ignores_everything(recorded):
    _, _, mem = recorded
    sink = Sink()
    replay(mem, sink)  # a no-op, and no error for any record type
    assert vars(sink) == {}  # it keeps nothing
