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
        library = _write(Writer, messages, chunk_size, compression)
        ours = _write(FastWriter, messages, chunk_size, compression)
        assert ours == library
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


def _write_batches(cls, messages, chunk_size: int, compression, seed: int, publish: bool):
    """``messages`` given to add_many in runs of random length (0 to 150), flushed and with
    metadata between runs at the places _write flushes; publish=False: publish = log time."""
    out = io.BytesIO()
    w = cls(out, chunk_size=chunk_size, compression=compression)
    w.start(profile="", library="test")
    sid = w.register_schema("s", "protobuf", b"schema")
    channels = [w.register_channel(f"/c{i}", "protobuf", sid) for i in range(3)]
    rng, k = np.random.default_rng(seed), 0
    while k < len(messages):
        run = messages[k : k + int(rng.integers(0, 151))]
        c, t, d, p, s = (list(x) for x in zip(*run)) if run else ([],) * 5
        w.add_many([channels[i] for i in c], t, d, s, p if publish else None)
        k += len(run)
        if rng.random() < 0.3:
            w.flush()
        if rng.random() < 0.1:
            w.add_metadata("m", {"k": str(k)})
    w.finish()
    return out.getvalue()


def test_add_many_writes_the_bytes_of_add_message_one_by_one():
    for seed, chunk_size, compression, publish in (
        (4, 1024 * 1024, CompressionType.ZSTD, True),
        (5, 4096, CompressionType.ZSTD, True),  # chunks closed by size inside a run
        (6, 1500, CompressionType.NONE, False),  # a chunk or more a run
        (7, 200, CompressionType.NONE, True),  # a chunk a message
    ):
        messages = _messages(seed, 900)
        if not publish:
            messages = [(c, t, d, t, s) for c, t, d, _, s in messages]
        args = (messages, chunk_size, compression, seed)
        library = _write_batches(_OneByOne, *args, publish)
        assert _write_batches(FastWriter, *args, publish) == library
        assert library == _write_batches(_OneByOne, *args, True)  # what publish=False means
    unchunked = FastWriter(io.BytesIO(), use_chunking=False)
    assert not unchunked._fast  # and add_many falls back to add_message:
    assert _write_batches(
        lambda out, **k: FastWriter(out, use_chunking=False, **k), *args, True
    ) == _write_batches(lambda out, **k: _OneByOne(out, use_chunking=False, **k), *args, True)


class _OneByOne(Writer):
    """The library's Writer, given add_many as add_message one message at a time."""

    def add_many(self, channel_ids, log_times, datas, sequences, publish_times=None):
        publish = log_times if publish_times is None else publish_times
        for message in zip(channel_ids, log_times, datas, publish, sequences):
            self.add_message(*message)
