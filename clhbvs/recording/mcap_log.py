"""MCAP writer and reader for run logs (JSON messages with JSON Schemas, sim-time stamps)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from clhbvs.recording.schema import EVENT_FIELDS, TOPICS, json_schema

EVENTS_TOPIC = "/clhbvs/events"


def _events_schema() -> bytes:
    props = {k: {"type": "number" if k == "t" else "string", "description": v}
             for k, v in EVENT_FIELDS.items()}
    return json.dumps({"title": EVENTS_TOPIC, "type": "object", "properties": props,
                       "required": list(EVENT_FIELDS)}, ensure_ascii=False).encode()


class McapLog:
    """Append-only MCAP log. ``write`` takes a dict of numbers / arrays at sim time ``t``."""

    def __init__(self, path: str | Path, library: str, chunk_size: int = 256 * 1024):
        self._file = open(path, "wb")
        self._w = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile="", library=library)
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        for topic, fields in TOPICS.items():
            sid = self._w.register_schema(
                name=topic.strip("/").replace("/", "."), encoding="jsonschema",
                data=json_schema(topic, fields),
            )
            self._channels[topic] = self._w.register_channel(
                topic=topic, message_encoding="json", schema_id=sid
            )
            self._seq[topic] = 0
        sid = self._w.register_schema(name="clhbvs.events", encoding="jsonschema",
                                      data=_events_schema())
        self._channels[EVENTS_TOPIC] = self._w.register_channel(
            topic=EVENTS_TOPIC, message_encoding="json", schema_id=sid)
        self._seq[EVENTS_TOPIC] = 0
        self._image_cls = None

    def write_image(self, topic: str, t: float, data: bytes, fmt: str) -> None:
        """A foxglove.CompressedImage (protobuf) in the camera frame ``camera``."""
        if self._image_cls is None:
            from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
            from mcap_protobuf.schema import register_schema

            self._image_cls = CompressedImage
            sid = register_schema(self._w, CompressedImage)
            self._channels[topic] = self._w.register_channel(
                topic=topic, message_encoding="protobuf", schema_id=sid)
            self._seq[topic] = 0
        stamp = int(round(t * 1e9))
        msg = self._image_cls(frame_id="camera", data=data, format=fmt)
        msg.timestamp.seconds, msg.timestamp.nanos = divmod(stamp, 1_000_000_000)
        self._w.add_message(self._channels[topic], stamp, msg.SerializeToString(), stamp,
                            self._seq[topic])
        self._seq[topic] += 1

    def write(self, topic: str, t: float, msg: dict[str, Any]) -> None:
        stamp = int(round(t * 1e9))
        data = json.dumps(msg, separators=(",", ":")).encode()
        self._w.add_message(self._channels[topic], stamp, data, stamp, self._seq[topic])
        self._seq[topic] += 1

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._w.add_metadata(name, data)

    def close(self) -> None:
        self._w.finish()
        self._file.close()


def read_log(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """topic → field → array stacked over ticks (scalars (T,), vectors (T, n))."""
    path = Path(path)
    rows: dict[str, list[dict]] = {t: [] for t in TOPICS}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _, channel, message in reader.iter_messages(topics=list(TOPICS)):
            rows[channel.topic].append(json.loads(message.data))
    out: dict[str, dict[str, np.ndarray]] = {}
    for topic, fields in TOPICS.items():
        msgs = rows[topic]
        out[topic] = {name: np.array([m[name] for m in msgs], float) for name in fields}
    return out


def read_events(path: str | Path) -> list[dict]:
    with open(path, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[EVENTS_TOPIC])]


def read_images(path: str | Path, every: int = 1) -> list[tuple[float, bytes]]:
    """(sim time, encoded bytes) of the logged camera frames (every n-th)."""
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    out = []
    with open(path, "rb") as f:
        for i, (_, _, m) in enumerate(make_reader(f).iter_messages(topics=["/camera/image"])):
            if i % every == 0:
                out.append((m.log_time * 1e-9, CompressedImage.FromString(m.data).data))
    return out


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        return {m.name: dict(m.metadata) for m in reader.iter_metadata()}
