"""The mcap library's Writer with a cheaper ``add_message``: the same bytes, a quarter of the cost.

``mcap.writer.Writer.add_message`` builds a Message record object and writes it field by field
(≈ 5 µs a message; a paper run writes 23 000), and a chunk's message index takes two packs a
message. Here the record is one ``struct.pack`` into the current chunk, with the same
statistics, chunk bounds and message index entries (an index one pack), so the file is
byte for byte the library's (tests/test_mcap_writer.py writes both and compares). It reaches
into the Writer's private state; where that state is not what this code expects (another mcap
version), the library's own ``add_message`` is used.

``add_many`` adds a batch (McapLog's messages of a flush, its /plots at close) with the
bookkeeping done once a chunk. Chunks are compressed on the caller's thread: on a worker
thread the loop's share drops by nothing measurable (the GIL goes back and forth) and the
worker costs 2-3 % of a run's time (docs/performance.md).
"""

from __future__ import annotations

import struct
from bisect import bisect_right
from collections import Counter
from collections.abc import Sequence
from itertools import accumulate, chain, islice
from typing import Any

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

# opcode, record length, channel id, sequence, log time, publish time
_MESSAGE = struct.Struct("<BQHIQQ")
_BODY = _MESSAGE.size - 9  # the fields after opcode and length


class _Index(MessageIndex):
    """A chunk's message index written with one pack (the library writes 2 per message)."""

    def write(self, stream) -> None:
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(self.records) * 16)
        stream.write(struct.pack(f"<{2 * len(self.records)}Q", *chain.from_iterable(self.records)))
        stream.finish_record()


class FastWriter(Writer):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # what was registered, for a live server that republishes the log's messages
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channel_specs: dict[str, tuple[str, int, dict[str, str]]] = {}
        names = ("statistics", "chunk_builder", "chunk_size", "finalize_chunk")
        found: list[Any] = [getattr(self, f"_Writer__{n}", None) for n in names]
        builder = found[1]
        buffer = getattr(getattr(builder, "record_writer", None), "_buffer", None)
        self._fast = None not in found and buffer is not None
        if self._fast:
            self._stats, self._builder, self._chunk_size, self._finalize = found

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        if not self._fast:
            return super().add_message(channel_id, log_time, data, publish_time, sequence)
        st, cb = self._stats, self._builder
        if st.message_count == 0 or log_time < st.message_start_time:
            st.message_start_time = log_time
        if log_time > st.message_end_time:
            st.message_end_time = log_time
        st.channel_message_counts[channel_id] += 1
        st.message_count += 1
        if cb.num_messages == 0 or log_time < cb.message_start_time:
            cb.message_start_time = log_time
        if log_time > cb.message_end_time:
            cb.message_end_time = log_time
        index = cb.message_indices.get(channel_id)
        if index is None:
            index = cb.message_indices[channel_id] = _Index(channel_id=channel_id, records=[])
        buffer = cb.record_writer._buffer
        index.records.append((log_time, buffer.tell()))
        cb.num_messages += 1
        buffer.write(
            _MESSAGE.pack(
                Opcode.MESSAGE, _BODY + len(data), channel_id, sequence, log_time, publish_time
            )
        )
        buffer.write(data)
        if buffer.tell() > self._chunk_size:
            self._finalize()

    def add_many(
        self,
        channel_ids: Sequence[int],
        log_times: Sequence[int],
        datas: Sequence[bytes],
        sequences: Sequence[int],
        publish_times: Sequence[int] | None = None,
    ) -> None:
        """``add_message`` of each message in turn (publish times: the log times unless given),
        the same bytes; the bookkeeping done a run of messages at a time, a run per chunk."""
        publish = log_times if publish_times is None else publish_times
        if not self._fast:
            for message in zip(channel_ids, log_times, datas, publish, sequences):
                super().add_message(*message)
            return
        start, n = 0, len(datas)
        while start < n:
            buffer = self._builder.record_writer._buffer
            # offsets[k]: where message start + k begins; add_message ends the chunk after
            # the first message that takes the buffer past chunk_size
            sizes = (_MESSAGE.size + len(d) for d in islice(datas, start, n))
            offsets = list(accumulate(sizes, initial=buffer.tell()))
            over = bisect_right(offsets, self._chunk_size, lo=1)  # n - start + 1: none
            count = min(over, n - start)
            run = slice(start, start + count)
            self._add_run(
                buffer, offsets, channel_ids[run], log_times[run], datas[run], publish[run],
                sequences[run],
            )  # fmt: skip
            start += count
            if count == over:
                self._finalize()

    def _add_run(self, buffer, offsets, channels, times, datas, publish, sequences) -> None:
        """Messages that all go into the current chunk, ``offsets`` where each begins."""
        st, cb = self._stats, self._builder
        first, last = min(times), max(times)
        if st.message_count == 0 or first < st.message_start_time:
            st.message_start_time = first
        if last > st.message_end_time:
            st.message_end_time = last
        if cb.num_messages == 0 or first < cb.message_start_time:
            cb.message_start_time = first
        if last > cb.message_end_time:
            cb.message_end_time = last
        st.message_count += len(datas)
        cb.num_messages += len(datas)
        records = {}
        for channel_id, count in Counter(channels).items():  # in order of first message
            st.channel_message_counts[channel_id] += count
            index = cb.message_indices.get(channel_id)
            if index is None:
                index = cb.message_indices[channel_id] = _Index(channel_id=channel_id, records=[])
            records[channel_id] = index.records
        for channel_id, log_time, offset in zip(channels, times, offsets):
            records[channel_id].append((log_time, offset))
        pack, op = _MESSAGE.pack, Opcode.MESSAGE
        buffer.write(
            b"".join(
                [
                    part
                    for c, s, t, p, d in zip(channels, sequences, times, publish, datas)
                    for part in (pack(op, _BODY + len(d), c, s, t, p), d)
                ]
            )
        )

    def register_schema(self, name: str, encoding: str, data: bytes):
        sid = super().register_schema(name, encoding, data)
        self.schemas[sid] = (name, encoding, data)
        return sid

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict | None = None
    ) -> int:
        cid = super().register_channel(topic, message_encoding, schema_id, dict(metadata or {}))
        self.channel_specs[topic] = (message_encoding, schema_id, dict(metadata or {}))
        return cid
