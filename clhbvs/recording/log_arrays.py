"""A log's own channels (clhbvs.Tick, clhbvs.GroundTruth) read into arrays, fast.

The mcap library reads a record field by field and the protobuf classes give a message's
values one attribute at a time: 3 s for the 24 000 ticks of an 800-s run, most of what
``clhbvs metrics`` takes. Here each chunk is cut into its records with ``struct``, and the
messages of one layout (the same bytes at the same places but the doubles: proto3 leaves out a
scalar whose bits are zero, so a run has a few layouts) are decoded together by NumPy, columns
viewed straight from the bytes. Field names and numbers come from the schema stored in the
file, as a protobuf reader takes them. The result is ``read_log``'s through the library to the
bit (tests/test_log_arrays.py); anything this code does not expect (no summary, a CRC that does
not match, another compression, a message it cannot cut) returns None, and the library path
then reads or refuses the file as before.
"""

from __future__ import annotations

import struct
import zlib
from contextlib import closing
from pathlib import Path

import numpy as np
from google.protobuf import descriptor_pb2
from mcap.reader import make_reader

_MESSAGE, _CHUNK = 0x05, 0x06
_U64, _U32, _U16 = struct.Struct("<Q"), struct.Struct("<I"), struct.Struct("<H")
_REPEATED = descriptor_pb2.FieldDescriptorProto.LABEL_REPEATED
_DOUBLE = descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE


def _schema_fields(schema) -> dict[int, tuple[str, bool]] | None:
    """field number → (name, repeated) of a message of doubles, from its stored schema."""
    if schema is None or schema.encoding != "protobuf":
        return None
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    package, _, name = schema.name.rpartition(".")
    for file in fds.file:
        for message in file.message_type:
            if file.package == package and message.name == name:
                if any(f.type != _DOUBLE for f in message.field):
                    return None
                return {f.number: (f.name, f.label == _REPEATED) for f in message.field}
    return None


def _chunk_records(f, index) -> bytes | None:
    f.seek(index.chunk_start_offset)
    head = f.read(9 + 8 * 3 + 4 + 4)
    if len(head) < 41 or head[0] != _CHUNK:
        return None
    size = _U64.unpack_from(head, 25)[0]
    crc = _U32.unpack_from(head, 33)[0]
    n_compression = _U32.unpack_from(head, 37)[0]
    compression = f.read(n_compression).decode()
    n_data = _U64.unpack(f.read(8))[0]
    data = f.read(n_data)
    if len(data) != n_data:
        return None
    if compression == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    elif compression != "":
        return None
    if len(data) != size or (crc and zlib.crc32(data) != crc):
        return None
    return data


def _chunks(path: str | Path, topics: list[str]):
    """(topic → field table, an iterator of (topic → [message bytes]) a chunk at a time, in
    file order, ending with None where the file is not what this code expects), or None."""
    f = open(path, "rb")
    try:
        summary = make_reader(f).get_summary()
    except Exception:  # a damaged file: the library path says what is wrong
        f.close()
        return None
    if summary is None or not summary.chunk_indexes:
        f.close()
        return None
    wanted, fields = {}, {}
    for cid, channel in summary.channels.items():
        if channel.topic in topics and channel.message_encoding == "protobuf":
            table = _schema_fields(summary.schemas.get(channel.schema_id))
            if table is None:
                f.close()
                return None
            wanted[cid], fields[channel.topic] = channel.topic, table

    def each():
        with f:
            for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                data = _chunk_records(f, index)
                if data is None:
                    yield None
                    return
                out: dict[str, list[memoryview]] = {t: [] for t in topics}
                view, pos, end = memoryview(data), 0, len(data)
                while pos < end:
                    length = _U64.unpack_from(data, pos + 1)[0]
                    if data[pos] == _MESSAGE:
                        topic = wanted.get(_U16.unpack_from(data, pos + 9)[0])
                        if topic is not None:
                            out[topic].append(view[pos + 31 : pos + 9 + length])
                    pos += 9 + length
                yield out if pos == end else None

    return fields, each()


def _layout(msg: bytes, table: dict[int, tuple[str, bool]]):
    """[(name, offset of its first double, count)] and the offsets of the other bytes, or None."""
    fields: list[tuple[str, int, int]] = []
    keys: list[int] = []
    pos = 0
    while pos < len(msg):
        start, key, shift = pos, 0, 0
        while True:  # the key's varint
            b = msg[pos]
            key |= (b & 0x7F) << shift
            pos, shift = pos + 1, shift + 7
            if not b & 0x80:
                break
        number, wire = key >> 3, key & 7
        name, repeated = table.get(number, (None, False))
        if name is None:
            return None
        if wire == 1 and not repeated:
            count = 1
        elif wire == 2 and repeated:
            n, shift = 0, 0
            while True:
                b = msg[pos]
                n |= (b & 0x7F) << shift
                pos, shift = pos + 1, shift + 7
                if not b & 0x80:
                    break
            if n % 8:
                return None
            count = n // 8
        else:
            return None
        keys.extend(range(start, pos))
        fields.append((name, pos, count))
        pos += 8 * count
    return (fields, np.array(keys, dtype=np.intp)) if pos == len(msg) else None


def _decode(msgs: list, table: dict, fields: dict) -> dict[str, np.ndarray] | None:
    """field name → values stacked over the messages (``fields``: name → (length or 0,
    description)), a layout at a time; None where the library path must decide."""
    out = {name: np.zeros((len(msgs), n) if n else len(msgs)) for name, (n, _) in fields.items()}
    by_length: dict[int, list[int]] = {}
    for i, m in enumerate(msgs):
        by_length.setdefault(len(m), []).append(i)
    for rows in by_length.values():
        stacked = np.frombuffer(b"".join(msgs[i] for i in rows), np.uint8).reshape(len(rows), -1)
        rows_at = np.array(rows)
        left = np.arange(len(rows))
        while left.size:
            layout = _layout(bytes(stacked[left[0]]), table)
            if layout is None:
                return None
            found, keys = layout
            same = left[(stacked[np.ix_(left, keys)] == stacked[left[0], keys]).all(axis=1)]
            block, at = stacked[same], rows_at[same]
            present = set()
            for name, offset, count in found:
                present.add(name)
                if name not in out:
                    continue
                n = fields[name][0]
                if count != (n or 1):
                    return None  # a vector of another length: the library path decides
                cols = np.ascontiguousarray(block[:, offset : offset + 8 * count]).view("<f8")
                out[name][at] = cols if n else cols[:, 0]
            if any(fields[name][0] for name in out if name not in present):
                return None  # an empty vector
            left = left[~np.isin(left, same)]
    return out


def read_arrays(
    path: str | Path, wanted: dict[str, dict[str, tuple[int, str]]]
) -> dict[str, dict[str, np.ndarray]] | None:
    """``read_log``'s result for ``wanted`` (topic → its fields, schema.py's tables), or None.
    Decoded a chunk at a time: the memory it needs is the result's and a chunk's."""
    found = _chunks(path, list(wanted))
    if found is None:
        return None
    tables, chunks = found
    parts: dict[str, list[dict[str, np.ndarray]]] = {t: [] for t in wanted}
    seen: dict[str, bool] = {t: False for t in wanted}
    with closing(chunks):  # the file, closed if this stops early
        for chunk in chunks:
            if chunk is None:
                return None
            for topic, fields in wanted.items():
                msgs = chunk[topic]
                if not msgs:
                    continue
                seen[topic] = True
                table = tables.get(topic, {})
                known = {name for name, _ in table.values()}  # a log older than a field
                decoded = _decode(msgs, table, {k: v for k, v in fields.items() if k in known})
                if decoded is None:
                    return None
                parts[topic].append(decoded)
    out: dict[str, dict[str, np.ndarray]] = {}
    for topic, fields in wanted.items():
        if not seen[topic]:
            out[topic] = _decode([], {}, fields) or {}
            continue
        names = parts[topic][0].keys()
        out[topic] = {k: np.concatenate([p[k] for p in parts[topic]]) for k in names}
        parts[topic] = []
    return out
