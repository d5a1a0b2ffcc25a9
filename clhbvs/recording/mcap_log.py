"""MCAP writer and reader for run logs: protobuf throughout, readable by Foxglove and Rerun.

Channels (log and publish times are sim time in ns):

* ``/clhbvs/tick``, ``/clhbvs/ground_truth``, ``/clhbvs/events``: clhbvs.Tick / GroundTruth /
  Event (self-describing protobuf, see protobuf_schema.py);
* ``/tf``: foxglove.FrameTransforms — base → camera (true), base → camera_estimate (where θ̂ puts
  it), base → tag, base → the robot's link frames;
* ``/camera/calibration``: foxglove.CameraCalibration (K, P) in frame ``camera``;
* ``/camera/image``: foxglove.CompressedImage (rendered camera);
* ``/tag/pose``: foxglove.PoseInFrame of the tag in ``base``;
* ``/plots/<panel>``: std_msgs/msg/Float64MultiArray (ROS 2, CDR), one per panel of panels.py,
  its series in the order of the channel's ``series`` metadata (names separated by "; "): what
  Rerun's `mcap convert` turns into plots, and Foxglove plots as ``/plots/<panel>.data[i]``.
  At PLOT_HZ (every tick's values are in /clhbvs/tick), written when the log is closed (a
  killed run's salvaged log has none).

``/camera/image`` exists only where there are images (the rendered camera model).

The resolved config, the set-up and the final manifest are MCAP metadata records.
"""

from __future__ import annotations

from array import array
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import register_schema

from clhbvs.recording import ros2, topics
from clhbvs.recording.flat_pack import FlatPacker, TransformsPacker
from clhbvs.recording.log_arrays import read_arrays
from clhbvs.recording.mcap_writer import FastWriter
from clhbvs.recording.panels import PANELS, plot_values
from clhbvs.recording.protobuf_schema import PACKAGE, descriptor_set_bytes, message_classes
from clhbvs.recording.records import (
    CameraInfo,
    Event,
    GroundTruth,
    Image,
    Record,
    TickRecord,
    Transforms,
)
from clhbvs.recording.schema import TICK_FIELDS, TOPICS, TRUTH_FIELDS
from clhbvs.recording.sink import Sink

_OWN = {topics.TICK: "Tick", topics.GROUND_TRUTH: "GroundTruth", topics.EVENTS: "Event"}
# the plot channels' rate: 1 000 points a series in a 100-s run; at the camera's 30 Hz their
# 33 000 messages cost 0.6 s a run in the mcap library's writer
PLOT_HZ = 10.0
_FOXGLOVE = {
    topics.TF: FrameTransforms,
    topics.CAMERA_CALIBRATION: CameraCalibration,
    topics.CAMERA_IMAGE: CompressedImage,
    topics.TAG_POSE: PoseInFrame,
}


def _serializer(cls: type) -> Callable[[Any], bytes]:
    return lambda record: cls(**vars(record)).SerializeToString()


def _stamp(msg, ns: int) -> None:
    msg.seconds, msg.nanos = divmod(ns, 1_000_000_000)


_PLOT_TICK: tuple[str, ...] = ("t", "p", "p_d", "e_v", "e_w", "z_hat", "z_d", "psi_min_eig")
_PLOT_TICK += ("eps_p", "eps_p_ref", "theta_hat", "tau")
_PLOT_TRUTH = ("theta", "z")


class _PlotRows:
    """The values of the /plots channels, kept at PLOT_HZ as the ticks come (every n-th tick,
    n from the first two ticks' spacing), a flat row of doubles a kept tick: not the records
    (300 MiB in an 800-s run), nor an array a field (1.8 kB a row where the doubles are 0.4)."""

    FIELDS = (*_PLOT_TICK, *_PLOT_TRUTH)

    def __init__(self):
        self.rows: list[array] = []
        self.widths: tuple[int | None, ...] | None = None  # fields' lengths (None: a scalar)
        self.width = 0  # a row's
        self.n = 0  # ticks seen
        self.step = 0  # known from the second tick on
        self.t0 = 0.0

    def add(self, tick: TickRecord, truth: GroundTruth) -> None:
        i, self.n = self.n, self.n + 1
        if i == 0:
            self.t0 = tick.t
        elif i == 1:
            self.step = max(1, round(1.0 / (PLOT_HZ * (tick.t - self.t0))))
        if i % (self.step or 1) and i != 1:
            return
        tk, gt = vars(tick), vars(truth)
        values = [tk[f] for f in _PLOT_TICK] + [gt[f] for f in _PLOT_TRUTH]
        if self.widths is None:  # from the first row
            self.widths = tuple(np.size(v) if np.ndim(v) else None for v in values)
            self.width = sum(1 if w is None else w for w in self.widths)
        flat: list = []
        for v in values:  # lists and floats, as the records hold them: 5× cheaper than hstack
            if type(v) is list:
                flat += v
            else:
                flat.append(v)
        try:
            row = array("d", flat)
        except TypeError:  # an array among them
            row = array("d", np.hstack(values).astype(float).tolist())
        if len(row) != self.width:
            raise ValueError("a tick's plotted fields changed length during the run")
        self.rows.append(row)
        if i == 1 and self.step != 1:
            self.rows.pop()  # kept only to learn the spacing

    def columns(self, start: int = 0) -> tuple[dict, dict]:
        rows = self.rows[start:]
        table = np.frombuffer(b"".join(rows), float).reshape(len(rows), self.width).copy()
        out, at = {}, 0
        for f, w in zip(self.FIELDS, self.widths or (None,) * len(self.FIELDS)):
            out[f] = table[:, at] if w is None else table[:, at : at + w]
            at += 1 if w is None else w
        return {f: out[f] for f in _PLOT_TICK}, {f: out[f] for f in _PLOT_TRUTH}


class McapLog(Sink):
    """Append-only MCAP log with the channels above."""

    def __init__(
        self,
        path: str | Path,
        library: str,
        chunk_size: int = 1024 * 1024,
        flush_every_s: float = 1.0,
        images: bool = True,
        plots: bool = True,
        tee: Callable[[list[tuple[str, int, bytes]]], None] | None = None,
        live_plots: bool = False,
    ):
        """``images``: a /camera/image channel (the rendered camera); ``plots``: the /plots/*
        channels, written at close from the ticks kept until then; ``tee``: given the
        (topic, log time ns, bytes) of the messages added, once a flush (the Rerun recorder
        reads the run from them: rerun_child.py); ``live_plots``: the tee is given the /plots
        messages of each flush's ticks too (a live Foxglove view; the file has them at close)."""
        self._file = self._open(path)
        self._w = FastWriter(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile="", library=library)
        self._classes = message_classes()
        self._flush_every = flush_every_s
        self._next_flush = flush_every_s
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        for topic, name in _OWN.items():
            # one FileDescriptorSet holds all three messages; the schema name picks the type
            sid = self._w.register_schema(
                name=f"{PACKAGE}.{name}", encoding="protobuf", data=descriptor_set_bytes()
            )
            self._add_channel(topic, sid)
        for topic, cls in _FOXGLOVE.items():
            if topic != topics.CAMERA_IMAGE or images:
                self._add_channel(topic, register_schema(self._w, cls))
        self._plots = _PlotRows() if plots else None
        self._pending: list[Record] = []
        self._batch: tuple[list, list, list, list] = ([], [], [], [])  # channel, ns, data, seq
        self._tee = tee
        self._teed: list[tuple[str, int, bytes]] = []
        self._live_plots = live_plots and plots and tee is not None
        self._plots_teed = 0  # plot rows handed to the tee so far
        self._last_tick: TickRecord | None = None
        if plots:
            sid = self._w.register_schema(ros2.NAME, "ros2msg", ros2.DEFINITION.encode())
            for key, panel in PANELS.items():
                names = "; ".join(name for _, name in panel.series)
                self._channels[f"/plots/{key}"] = self._w.register_channel(
                    f"/plots/{key}", "cdr", sid, metadata={"series": names}
                )
                self._seq[f"/plots/{key}"] = 0
        self._own: dict[type, tuple[str, Callable[[Any], bytes]]] = {
            TickRecord: (topics.TICK, FlatPacker(TICK_FIELDS, self._classes["Tick"])),
            GroundTruth: (
                topics.GROUND_TRUTH, FlatPacker(TRUTH_FIELDS, self._classes["GroundTruth"])
            ),
            Event: (topics.EVENTS, _serializer(self._classes["Event"])),
        }  # fmt: skip
        self._pack_tf = TransformsPacker()
        self._others: dict[type, Callable[[Any], None]] = {
            Transforms: self._transforms,
            Image: self._image,
            CameraInfo: self._calibration,
        }

    @staticmethod
    def _open(path: str | Path):
        return open(path, "wb")

    def _add_channel(self, topic: str, schema_id: int) -> None:
        self._channels[topic] = self._w.register_channel(
            topic=topic, message_encoding="protobuf", schema_id=schema_id
        )
        self._seq[topic] = 0

    def _add(self, topic: str, t: float, data: bytes) -> None:
        """A message for the writer at the drain's end (add_many: a batch costs less)."""
        ns = int(round(t * 1e9))
        channels, times, datas, sequences = self._batch
        channels.append(self._channels[topic])
        times.append(ns)
        datas.append(data)
        sequences.append(self._seq[topic])
        self._seq[topic] += 1
        if self._tee is not None:
            self._teed.append((topic, ns, data))

    def write(self, record: Record) -> None:
        self._pending.append(record)

    def end_tick(self, t: float) -> None:
        # records wait for the next flush and are then encoded in one pass (half the cost of
        # encoding each as it comes, in between physics steps); flushed between ticks, so
        # chunks hold whole ticks and a killed run loses at most about flush_every_s of sim time
        if t >= self._next_flush:
            self._drain()
            self._w.flush()
            self._next_flush = t + self._flush_every

    def _drain(self) -> None:
        """Encode and add the records written since the last drain, in their order."""
        own, others, plots = self._own, self._others, self._plots
        for record in self._pending:
            kind = type(record)
            if kind in own:
                topic, encode = own[kind]
                self._add(topic, record.t, encode(record))
                if plots is not None:  # a tick's truth follows its TickRecord
                    if isinstance(record, TickRecord):
                        self._last_tick = record
                    elif isinstance(record, GroundTruth) and self._last_tick is not None:
                        plots.add(self._last_tick, record)
            else:
                others[kind](record)
        self._pending.clear()
        if self._batch[0]:
            self._w.add_many(*self._batch)
            self._batch = ([], [], [], [])
        if self._live_plots and plots is not None and len(plots.rows) > self._plots_teed:
            for topic, ns, messages in self._plot_messages(self._plots_teed):
                self._teed += [(topic, t, data) for t, data in zip(ns, messages)]
            self._plots_teed = len(plots.rows)
        if self._tee is not None and self._teed:
            self._tee(self._teed)
            self._teed = []

    def _image(self, rec: Image) -> None:
        msg = CompressedImage(frame_id="camera", data=rec.data, format=rec.fmt)
        _stamp(msg.timestamp, int(round(rec.t * 1e9)))
        self._add(topics.CAMERA_IMAGE, rec.t, msg.SerializeToString())

    def _transforms(self, rec: Transforms) -> None:
        tag = next((i for i, f in enumerate(rec.frames) if f[1] == "tag"), None)
        tf, pose = self._pack_tf(int(round(rec.t * 1e9)), rec.frames, tag)
        if pose is not None:
            self._add(topics.TAG_POSE, rec.t, pose)
        self._add(topics.TF, rec.t, tf)

    def _calibration(self, rec: CameraInfo) -> None:
        t, K, width, height = rec.t, rec.K, rec.width, rec.height
        msg = CameraCalibration(
            frame_id="camera",
            width=width,
            height=height,
            distortion_model="plumb_bob",
            D=[0.0] * 5,
            K=np.asarray(K, float).reshape(-1).tolist(),
            R=np.eye(3).reshape(-1).tolist(),
            P=np.hstack([K, np.zeros((3, 1))]).reshape(-1).tolist(),
        )
        _stamp(msg.timestamp, int(round(t * 1e9)))
        self._add(topics.CAMERA_CALIBRATION, t, msg.SerializeToString())

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._drain()  # the records before it stay before it in the file
        self._w.add_metadata(name, data)

    def _plot_messages(self, start: int = 0) -> list[tuple[str, list[int], list[bytes]]]:
        """(topic, log times, CDR messages) of every /plots channel, from plot row ``start``."""
        assert self._plots is not None
        tk, gt = self._plots.columns(start)
        values = plot_values(tk, gt)
        ns = np.round(tk["t"] * 1e9).astype(np.int64).tolist()
        out = []
        for key, panel in PANELS.items():
            rows = np.column_stack([values[f"plots/{key}/{leaf}"] for leaf, _ in panel.series])
            names = "; ".join(name for _, name in panel.series)
            prefix = ros2.layout(names, rows.shape[1])
            out.append((f"/plots/{key}", ns, ros2.encode_rows(prefix, rows)))
        return out

    def _write_plots(self) -> None:
        if self._plots is None or not self._plots.rows:
            return
        for topic, ns, messages in self._plot_messages():
            self._w.add_many([self._channels[topic]] * len(ns), ns, messages, range(len(ns)))
            self._seq[topic] = len(ns)

    def channels(self) -> list[tuple[str, str, str, str, bytes, dict[str, str]]]:
        """(topic, message encoding, schema name, schema encoding, schema data, metadata) of
        every channel, in the order registered."""
        schemas, specs = self._w.schemas, self._w.channel_specs
        return [(topic, enc, *schemas[sid], meta) for topic, (enc, sid, meta) in specs.items()]

    def close(self) -> None:
        self._drain()
        self._write_plots()
        self._w.finish()
        self._file.close()


def _decoded(path: str | Path, topics: list[str]):
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        # file order: the log is written in time order, and a heap merge costs a third
        yield from reader.iter_decoded_messages(topics=topics, log_time_order=False)


def read_log(
    path: str | Path, only: Mapping[str, Iterable[str]] | None = None
) -> dict[str, dict[str, np.ndarray]]:
    """topic → field → array stacked over ticks (scalars (T,), vectors (T, n)).
    ``only``: topic → the fields wanted (the others are not decoded into arrays)."""
    wanted = TOPICS if only is None else {t: TOPICS[t] for t in only}
    if only is not None:
        wanted = {t: {k: wanted[t][k] for k in only[t]} for t in wanted}
    fast = read_arrays(path, wanted)  # the same arrays, decoded a layout at a time
    if fast is not None:
        return fast
    rows: dict[str, list] = {t: [] for t in wanted}
    for _, channel, _, msg in _decoded(path, list(wanted)):
        rows[channel.topic].append(msg)
    out: dict[str, dict[str, np.ndarray]] = {}
    for topic, fields in wanted.items():
        msgs = rows[topic]
        if msgs:  # a log written before a field existed simply lacks it
            known = set(msgs[0].DESCRIPTOR.fields_by_name)
            fields = {k: v for k, v in fields.items() if k in known}
        out[topic] = {
            name: np.array(
                [list(getattr(m, name)) if n else getattr(m, name) for m in msgs], float
            ).reshape((len(msgs), n) if n else (len(msgs),))
            for name, (n, _) in fields.items()
        }
    return out


def read_events(path: str | Path) -> list[dict]:
    return [
        {"t": m.t, "event": m.event, "detail": m.detail}
        for *_, m in _decoded(path, [topics.EVENTS])
    ]


def read_images(path: str | Path, every: int = 1) -> list[tuple[float, bytes]]:
    """(sim time, encoded bytes) of the logged camera frames (every n-th)."""
    return [
        (m.log_time * 1e-9, msg.data)
        for i, (_, _, m, msg) in enumerate(_decoded(path, [topics.CAMERA_IMAGE]))
        if i % every == 0
    ]


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        return {m.name: dict(m.metadata) for m in reader.iter_metadata()}
