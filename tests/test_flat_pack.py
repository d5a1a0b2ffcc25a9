"""The log's packed messages are protobuf's bytes: the per-tick records packed by struct
(recording/flat_pack.py) against the generated classes' SerializeToString, and the /tf and
/tag/pose messages of reused objects against messages built afresh."""

import math

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.reader import make_reader

from clhbvs.recording import topics
from clhbvs.recording.flat_pack import FlatPacker, varint
from clhbvs.recording.mcap_log import McapLog
from clhbvs.recording.protobuf_schema import message_classes
from clhbvs.recording.records import FrameTransform, GroundTruth, TickRecord, Transforms
from clhbvs.recording.schema import TICK_FIELDS, TRUTH_FIELDS

SPECIAL = (0.0, -0.0, math.nan, math.inf, -math.inf, 5e-324, 1e308, 1.0, -2.5)


def test_varint_is_protobufs():
    # protobuf's encoding guide: 1 → 01, 150 → 96 01, 300 → ac 02
    assert [varint(n) for n in (0, 1, 127, 128, 150, 300)] == [
        b"\x00", b"\x01", b"\x7f", b"\x80\x01", b"\x96\x01", b"\xac\x02"
    ]  # fmt: skip
    for n in (2**35 + 3, 2**63 - 1):
        b = varint(n)
        assert sum((x & 0x7F) << (7 * i) for i, x in enumerate(b)) == n
        assert all(x & 0x80 for x in b[:-1]) and not b[-1] & 0x80


def _records(rng, fields, kind, n):
    """``n`` records of ``kind``: random values, some scalars and array entries special (±0,
    NaN, ±inf, subnormal), now and then an array of another length than the schema's."""
    out = []
    for _ in range(n):
        d = {}
        for name, (length, _) in fields.items():
            if length == 0:
                d[name] = float(rng.choice(SPECIAL)) if rng.random() < 0.4 else rng.normal()
            else:
                m = length if rng.random() > 0.1 else int(rng.integers(0, length + 3))
                v = rng.normal(size=m) * 10.0 ** rng.integers(-5, 5)
                v[rng.random(m) < 0.2] = rng.choice(SPECIAL)
                d[name] = v.tolist()
        out.append(kind(**d))
    return out


@pytest.mark.parametrize(
    ("fields", "kind", "name"),
    [(TICK_FIELDS, TickRecord, "Tick"), (TRUTH_FIELDS, GroundTruth, "GroundTruth")],
)
def test_a_packed_record_is_the_protobuf_classs_bytes(fields, kind, name):
    cls = message_classes()[name]
    pack = FlatPacker(fields, cls)
    records = _records(np.random.default_rng(7), fields, kind, 400)
    zeros = {k: 0.0 for k, (n, _) in fields.items() if n == 0}
    records.append(kind(**{**vars(records[0]), **zeros}))  # every scalar left out
    for r in records:
        assert pack(r) == cls(**vars(r)).SerializeToString(), vars(r)
    fitting = [
        r for r in records
        if all(len(getattr(r, k)) == n for k, (n, _) in fields.items() if n)
    ]  # fmt: skip
    zero_sets = {
        frozenset(k for k, (n, _) in fields.items() if n == 0 and str(getattr(r, k)) == "0.0")
        for r in fitting
    }
    assert len(fitting) > 20 and len(pack._packers) == len(zero_sets)  # one layout a zero set


def _transforms(rng, n):
    """Ticks' frames as the loop writes them: three, every third tick the links too; poses with
    zeros and −0.0 among their numbers, as NumPy arrays or tuples; from t = 0 (an empty
    timestamp) to 200 s."""
    out = []
    for k in range(n):
        names = ["camera", "camera_estimate", "tag"] + (
            [f"link{i}" for i in range(8)] if k % 3 == 0 else []
        )
        frames = []
        for child in names:
            p, q = rng.normal(size=3), rng.normal(size=4)
            p[rng.random(3) < 0.2], q[rng.random(4) < 0.2] = 0.0, -0.0
            if child.startswith("link"):
                p, q = tuple(p.tolist()), tuple(q.tolist())
            frames.append(FrameTransform("base", child, p, q))
        out.append(Transforms(k / 30.0 + 200.0 * (k > n - 4), frames))  # seconds of 2 bytes
    return out


def test_the_tf_and_tag_pose_messages_are_those_built_afresh(tmp_path):
    recs = _transforms(np.random.default_rng(3), 40)
    log = McapLog(tmp_path / "tf.mcap", "test", images=False, plots=False)
    for r in recs:
        log.write(r)
        log.end_tick(r.t)
    log.close()
    got: dict[str, list[bytes]] = {topics.TF: [], topics.TAG_POSE: []}
    with open(tmp_path / "tf.mcap", "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=list(got)):
            got[channel.topic].append(message.data)
    want_tf, want_pose = [], []
    for r in recs:
        sec, nanos = divmod(int(round(r.t * 1e9)), 1_000_000_000)
        stamp = {"seconds": sec, "nanos": nanos}
        msg = FrameTransforms()
        for parent, child, p, q in r.frames:
            tr = dict(zip("xyz", map(float, p)))
            rot = dict(zip("xyzw", map(float, q)))
            msg.transforms.add(
                timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
                translation=tr, rotation=rot,
            )  # fmt: skip
            if child == "tag":
                pose = PoseInFrame(
                    timestamp=stamp, frame_id=parent, pose={"position": tr, "orientation": rot}
                )
                want_pose.append(pose.SerializeToString())
        want_tf.append(msg.SerializeToString())
    assert got[topics.TF] == want_tf
    assert got[topics.TAG_POSE] == want_pose


def test_plot_rows_keep_the_same_doubles_from_lists_or_arrays():
    """The /plots rows kept a tick: its fields' doubles whether the records hold lists (the
    loop's) or NumPy arrays (through hstack), every PLOT_HZ-th tick."""
    from clhbvs.recording.mcap_log import _PlotRows

    rng = np.random.default_rng(5)
    ticks = _records(rng, TICK_FIELDS, TickRecord, 60)
    truths = _records(rng, TRUTH_FIELDS, GroundTruth, 60)
    for k, (a, b) in enumerate(zip(ticks, truths)):
        for r, fields in ((a, TICK_FIELDS), (b, TRUTH_FIELDS)):
            for name, (n, _) in fields.items():
                if n:
                    setattr(r, name, rng.normal(size=n).tolist())
        a.t = b.t = k / 30.0
    as_lists, as_arrays = _PlotRows(), _PlotRows()
    for a, b in zip(ticks, truths):
        as_lists.add(a, b)
        arr = {k: np.asarray(v) if isinstance(v, list) else v for k, v in vars(a).items()}
        as_arrays.add(TickRecord(**arr), b)
    got, want = as_lists.columns(), as_arrays.columns()
    assert len(as_lists.rows) == 20  # ticks 0, 3, 6, … at 10 Hz of 30
    for g, w in zip(got, want):
        for name in g:
            np.testing.assert_array_equal(g[name], w[name])
    np.testing.assert_array_equal(got[0]["p"], np.array([t.p for t in ticks[::3]]))
