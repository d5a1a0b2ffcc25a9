"""The mcap library's Writer with a cheaper ``add_message``: the same bytes, a quarter of the cost.

``mcap.writer.Writer.add_message`` builds a Message record object and writes it field by field
(≈ 5 µs a message; a paper run writes 23 000), and a chunk's message index takes two packs a
message. Here the record is one ``struct.pack`` into the current chunk, with the same
statistics, chunk bounds and message index entries (an index one pack), so the file is
byte for byte the library's (tests/test_mcap_writer.py writes both and compares). It reaches
into the Writer's private state; where that state is not what this code expects (another mcap
version), the library's own ``add_message`` is used.
"""

from __future__ import annotations

import struct
from itertools import chain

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
        found = [getattr(self, f"_Writer__{n}", None) for n in names]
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
