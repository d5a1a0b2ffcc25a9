"""The fast MCAP writer writes the mcap library's bytes (recording/mcap_writer.py)."""

from __future__ import annotations

import io

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from clhbvs.recording.mcap_writer import FastWriter


def _write(cls, messages, chunk_size: int, compression) -> bytes:
    out = io.BytesIO()
    w = cls(out, chunk_size=chunk_size, compression=compression)
    w.start(profile="", library="test")
    sid = w.register_schema("s", "protobuf", b"schema")
    channels = [w.register_channel(f"/c{i}", "protobuf", sid) for i in range(3)]
    for k, (ch, log_time, data, publish_time, seq) in enumerate(messages):
        w.add_message(channels[ch], log_time, data, publish_time, seq)
        if k % 97 == 96:
            w.flush()  # chunks ended early, as McapLog does once a sim-second
        if k == 300:
            w.add_metadata("m", {"k": "v"})
    w.finish()
    return out.getvalue()


def _messages(seed: int, n: int = 700):
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.integers(0, 5_000_000, n))
    times[::50] -= 20_000_000  # some out of time order: the chunk and file bounds are min/max
    return [
        (
            int(rng.integers(3)),
            int(max(t, 0)),
            rng.bytes(int(rng.integers(0, 400))),
            int(rng.integers(0, 2**40)),
            int(rng.integers(0, 2**32)),
        )
        for t in times
    ]


def test_the_fast_writer_writes_the_librarys_bytes():
    for seed, chunk_size, compression in (
        (0, 1024 * 1024, CompressionType.ZSTD),
        (1, 4096, CompressionType.ZSTD),  # many chunks closed by size
        (2, 1500, CompressionType.NONE),
    ):
        messages = _messages(seed)
        ours = _write(FastWriter, messages, chunk_size, compression)
        assert ours == _write(Writer, messages, chunk_size, compression)
    reader = make_reader(io.BytesIO(ours), validate_crcs=True)
    read = [(m.log_time, m.data, m.publish_time, m.sequence) for *_, m in reader.iter_messages()]
    assert sorted(read) == sorted(m[1:] for m in messages)
    assert reader.get_summary().statistics.message_count == len(messages)


def test_the_fast_writer_falls_back_where_the_library_is_not_what_it_expects():
    def unchunked(cls):  # no chunk builder: the library's own add_message
        return lambda out, **k: cls(out, use_chunking=False, **k)

    messages = _messages(3, 200)
    assert not FastWriter(io.BytesIO(), use_chunking=False)._fast
    assert _write(unchunked(FastWriter), messages, 4096, CompressionType.NONE) == _write(
        unchunked(Writer), messages, 4096, CompressionType.NONE
    )
