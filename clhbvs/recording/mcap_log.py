"""MCAP writer and reader for run logs (JSON messages with JSON Schemas, sim-time stamps)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from clhbvs.recording.schema import TOPICS, json_schema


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


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as f:
        reader = make_reader(f)
        return {m.name: dict(m.metadata) for m in reader.iter_metadata()}
