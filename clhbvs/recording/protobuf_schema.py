"""Protobuf message types of the clhbvs channels, built at run time from ``schema.py``.

The MCAP stores each channel's FileDescriptorSet, so any protobuf-aware reader (Foxglove,
``rerun mcap convert``, ``mcap_protobuf``) decodes the messages without our code.
Vectors are ``repeated double``; scalars ``double``; event texts ``string``.
"""

from __future__ import annotations

from functools import lru_cache

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from clhbvs.recording.schema import EVENT_FIELDS, TICK_FIELDS, TRUTH_FIELDS

PACKAGE = "clhbvs"
MESSAGES = {"Tick": TICK_FIELDS, "GroundTruth": TRUTH_FIELDS}
_F = descriptor_pb2.FieldDescriptorProto


@lru_cache(maxsize=1)
def file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    fdp = descriptor_pb2.FileDescriptorProto(
        name="clhbvs/signals.proto", package=PACKAGE, syntax="proto3"
    )
    for name, fields in MESSAGES.items():
        m = fdp.message_type.add(name=name)
        for i, (fname, (n, _)) in enumerate(fields.items(), start=1):
            m.field.add(
                name=fname,
                number=i,
                type=_F.TYPE_DOUBLE,
                label=_F.LABEL_REPEATED if n else _F.LABEL_OPTIONAL,
            )
    ev = fdp.message_type.add(name="Event")
    for i, fname in enumerate(EVENT_FIELDS, start=1):
        ev.field.add(
            name=fname,
            number=i,
            label=_F.LABEL_OPTIONAL,
            type=_F.TYPE_DOUBLE if fname == "t" else _F.TYPE_STRING,
        )
    return fdp


@lru_cache(maxsize=1)
def message_classes() -> dict[str, type]:
    pool = descriptor_pool.DescriptorPool()
    pool.Add(file_descriptor())
    return {
        name: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{PACKAGE}.{name}"))
        for name in (*MESSAGES, "Event")
    }


def descriptor_set_bytes() -> bytes:
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.add().CopyFrom(file_descriptor())
    return fds.SerializeToString()
