"""The log's per-tick protobuf messages packed by one ``struct.pack`` each: the bytes protobuf's
``SerializeToString`` gives, without building message objects (tests/test_flat_pack.py compares
the two on every kind of value).

Protobuf writes a message's fields in number order: a double as its key and 8 bytes, left out
when it is +0.0 (proto3; −0.0 is written); a repeated double as its key, its byte length and its
doubles (packed), left out when empty; a string or a submessage as its key, its length and its
bytes. So a message whose arrays have known lengths, whose strings are known and whose zero
doubles are known has a fixed layout, one struct format; each packer keeps one for each such
layout it meets: a few for Tick (before and after T_e), about a hundred frames' in a paper run
(a link's exact zeros come and go, and change sign, as the arm moves).

* ``FlatPacker``: the Tick and GroundTruth messages (protobuf_schema.py), from their records;
  a record whose arrays do not have the schema's lengths goes through the protobuf class.
* ``TransformsPacker``: foxglove.FrameTransforms of a tick's frames, and the
  foxglove.PoseInFrame of one of them (the tag's).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping, Sequence
from math import copysign
from operator import itemgetter

import numpy as np


def varint(n: int) -> bytes:
    """Protobuf's base-128 varint of ``n`` ≥ 0."""
    out = bytearray()
    while n > 0x7F:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _key(number: int, wire: int) -> bytes:
    return varint(number << 3 | wire)


def _plus_zeros(values: Sequence) -> tuple[int, ...]:
    """The indices of the values that are +0.0 (−0.0 equals 0.0 but is written)."""
    out, i = [], -1
    for _ in range(values.count(0.0)):
        i = values.index(0.0, i + 1)
        if copysign(1.0, values[i]) > 0:
            out.append(i)
    return tuple(out)


# A layout: a list of parts, each constant bytes or (a Python expression of the packer's
# arguments, its struct format): compiled into one function and one struct.Struct.
_Part = bytes | tuple[str, str]


def _merged(parts: list[_Part]) -> list[_Part]:
    """``parts`` with each run of constant bytes joined into one."""
    out: list[_Part] = []
    for part in parts:
        if isinstance(part, bytes) and out and isinstance(out[-1], bytes):
            out[-1] += part
        else:
            out.append(part)
    return out


def _format(parts: list[_Part]) -> struct.Struct:
    return struct.Struct(
        "<" + "".join(f"{len(p)}s" if isinstance(p, bytes) else p[1] for p in parts)
    )


def _compile(parts: list[_Part], params: str) -> Callable[..., bytes]:
    """A function of ``params`` packing ``parts`` (expressions of the params) in one pack."""
    parts = _merged(parts)
    args = ", ".join(repr(p) if isinstance(p, bytes) else p[0] for p in parts)
    return eval(f"lambda {params}: pack({args})", {"pack": _format(parts).pack})  # noqa: S307


def _length(parts: list[_Part]) -> int:
    return sum(len(p) if isinstance(p, bytes) else struct.calcsize("<" + p[1]) for p in parts)


def _field(number: int, parts: list[_Part]) -> list[_Part]:
    """A length-delimited field (a string, a submessage) of ``parts``."""
    return [_key(number, 2) + varint(_length(parts)), *parts]


def _doubles(first: int, exprs: Sequence[str], zero: set[int], at: int) -> list[_Part]:
    """Double fields ``first``, ``first`` + 1, … of expressions ``exprs``, the values at
    ``at`` + i being those of ``zero`` left out."""
    return [
        p for i, e in enumerate(exprs) if at + i not in zero for p in (_key(first + i, 1), (e, "d"))
    ]


def _getter(names: list[str]) -> Callable[[dict], tuple]:
    """The values of ``names`` in a dict, as a tuple (itemgetter's, one name or none too)."""
    if len(names) >= 2:
        return itemgetter(*names)
    return lambda d: tuple(d[n] for n in names)


class FlatPacker:
    """``packer(record)``: the protobuf bytes of a record whose fields are ``fields`` (the
    schema's table: name → (length, 0 for a scalar; description)), numbered in that order."""

    def __init__(self, fields: Mapping[str, tuple[int, str]], cls: type):
        self._cls = cls  # for any record the packed form does not fit
        self._fields = [(name, i, n) for i, (name, (n, _)) in enumerate(fields.items(), 1)]
        scalars = [name for name, _, n in self._fields if n == 0]
        self._scalars = scalars
        self._get_scalars = _getter(scalars)
        self._get_arrays = _getter([name for name, _, n in self._fields if n])
        self._lengths = tuple(n for _, _, n in self._fields if n)
        self._packers: dict[tuple[int, ...], Callable[[dict], bytes]] = {}  # by zero scalars

    def __call__(self, record) -> bytes:
        d = vars(record)
        if tuple(map(len, self._get_arrays(d))) != self._lengths:
            return self._cls(**d).SerializeToString()
        values = self._get_scalars(d)
        zero = _plus_zeros(values) if 0.0 in values else ()
        pack = self._packers.get(zero)
        if pack is None:
            pack = self._packers[zero] = self._make({self._scalars[i] for i in zero})
        return pack(d)

    def _make(self, zero: set[str]) -> Callable[[dict], bytes]:
        parts: list[_Part] = []
        for name, number, n in self._fields:
            if n == 0 and name not in zero:
                parts += [_key(number, 1), (f"d[{name!r}]", "d")]
            elif n:
                parts += [_key(number, 2) + varint(8 * n), (f"*d[{name!r}]", f"{n}d")]
        return _compile(parts, "d")


def _timestamp(ns: int) -> bytes:
    """google.protobuf.Timestamp of ``ns`` ≥ 0 nanoseconds."""
    sec, nanos = divmod(ns, 1_000_000_000)
    return (b"\x08" + varint(sec) if sec else b"") + (b"\x10" + varint(nanos) if nanos else b"")


def _text(number: int, s: str) -> list[_Part]:
    b = s.encode()
    return _field(number, [b]) if b else []


class TransformsPacker:
    """``packer(ns, frames, pose_of)``: the foxglove.FrameTransforms bytes of ``frames``
    ((parent, child, translation xyz, rotation xyzw) each) stamped ``ns`` nanoseconds, and the
    foxglove.PoseInFrame bytes of frame ``pose_of`` (an index; None: no pose). A layout a
    frame (its names, zeros and timestamp length): the zeros of a link frame come and go as
    the arm moves, and a message's many layouts would each cost a compile."""

    def __init__(self):
        self._frames: dict[tuple, Callable[..., bytes]] = {}
        self._poses: dict[tuple, Callable[..., bytes]] = {}

    def __call__(
        self, ns: int, frames: Sequence[tuple], pose_of: int | None = None
    ) -> tuple[bytes, bytes | None]:
        ts = _timestamp(ns)
        n_ts, out, pose = len(ts), [], None
        for k, (parent, child, p, q) in enumerate(frames):
            v = p.tolist() if type(p) is np.ndarray else list(p)  # Python floats
            v += q.tolist() if type(q) is np.ndarray else q
            zero = _plus_zeros(v) if 0.0 in v else ()
            key = (parent, child, zero, n_ts)
            pack = self._frames.get(key)
            if pack is None:
                pack = self._frames[key] = _compile(_field(1, self._frame(*key)), "ts, v")
            out.append(pack(ts, v))
            if k == pose_of:
                pose_pack = self._poses.get(key)
                if pose_pack is None:
                    pose_pack = self._poses[key] = _compile(self._pose(*key), "ts, v")
                pose = pose_pack(ts, v)
        return b"".join(out), pose

    @staticmethod
    def _stamp_pose(zero: tuple[int, ...], n_ts: int) -> tuple[list[_Part], ...]:
        """The Timestamp, the Vector3 (or Point3) of v[0:3] and the Quaternion of v[3:7]."""
        z = set(zero)
        return (
            _field(1, [("ts", f"{n_ts}s")] if n_ts else []),
            _doubles(1, [f"v[{i}]" for i in range(3)], z, 0),
            _doubles(1, [f"v[{i}]" for i in range(3, 7)], z, 3),
        )

    def _frame(self, parent: str, child: str, zero: tuple[int, ...], n_ts: int) -> list[_Part]:
        stamp, translation, rotation = self._stamp_pose(zero, n_ts)
        return [
            *stamp, *_text(2, parent), *_text(3, child),
            *_field(4, translation), *_field(5, rotation),
        ]  # fmt: skip

    def _pose(self, parent: str, _child: str, zero: tuple[int, ...], n_ts: int) -> list[_Part]:
        stamp, position, orientation = self._stamp_pose(zero, n_ts)
        pose = [*_field(1, position), *_field(2, orientation)]
        return [*stamp, *_text(2, parent), *_field(3, pose)]
