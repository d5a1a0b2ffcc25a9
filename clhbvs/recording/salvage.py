"""Recover what a damaged or unfinished MCAP still holds (a killed run, a truncated copy, a
flipped byte) into a valid, indexed MCAP.

Records are read in order; a chunk whose data fails to decompress or whose CRC does not match
is skipped and counted; a broken record header ends the scan (nothing after it can be
located). Schemas, channels, metadata and every message of the intact chunks are rewritten.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import breakup_chunk
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from clhbvs.rundir import atomic_write_json, read_manifest


@dataclass
class SalvageReport:
    path: str
    file_bytes: int
    messages: int = 0
    chunks_ok: int = 0
    chunks_bad: int = 0
    complete: bool = False  # the file ended with its footer: nothing was lost
    stopped_at: str = ""  # why the scan ended early
    last_time_s: float | None = None
    topics: dict[str, int] = field(default_factory=dict)

    def summary(self) -> str:
        if self.complete and not self.chunks_bad:
            return f"{self.path}: intact ({self.messages} messages)"
        lost = []
        if self.chunks_bad:
            lost.append(f"{self.chunks_bad} damaged chunk(s) skipped")
        if not self.complete:
            lost.append(f"the rest is unreadable ({self.stopped_at})")
        t = f"{self.last_time_s:.3f} s" if self.last_time_s is not None else "—"
        return (
            f"{self.path}: damaged — recovered {self.messages} messages in "
            f"{self.chunks_ok} intact chunk(s), up to sim time {t}; " + "; ".join(lost)
        )


CHUNK_END = object()  # scan's mark after each intact chunk's records


def scan(path: str | Path):
    """Yield the records an MCAP still holds (CHUNK_END after each intact chunk's); returns a
    SalvageReport when exhausted."""
    path = Path(path)
    report = SalvageReport(str(path), path.stat().st_size)
    with open(path, "rb") as f:
        records = StreamReader(f, emit_chunks=True).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                report.complete = True
                break
            except Exception as exc:  # truncated file or a broken record header
                report.stopped_at = (
                    f"{type(exc).__name__} at byte {f.tell()} of {report.file_bytes}"
                )
                break
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception:
                    report.chunks_bad += 1
                    continue
                report.chunks_ok += 1
                yield from inner
                yield CHUNK_END
            else:
                yield record
            if isinstance(record, Footer):
                report.complete = True
                break
    return report


def salvage(src: str | Path, dst: str | Path) -> SalvageReport:
    """Write everything recoverable from ``src`` into a new, indexed MCAP ``dst``, a chunk for
    each of its intact chunks (a later damage to the copy costs a chunk, ≈ 1 s, not all)."""
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    pending: dict[int, Channel] = {}
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW  # never through a link
    with os.fdopen(os.open(dst, flags, 0o644), "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="", library="clhbvs-salvage")
        gen = scan(src)
        seen: set = set()
        counts: dict[str, int] = {}
        last_ns = None
        n = 0
        while True:
            try:
                rec = next(gen)
            except StopIteration as stop:
                report = stop.value
                break
            if rec is CHUNK_END:
                w.flush()  # (a chunk with no messages is not written)
            elif isinstance(rec, Schema) and rec.id not in schemas:
                schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel) and rec.id not in channels:
                pending[rec.id] = rec
            elif isinstance(rec, Metadata) and rec.name not in seen:
                seen.add(rec.name)
                w.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Message):
                ch = pending.get(rec.channel_id)
                if ch is None:
                    continue
                if rec.channel_id not in channels:
                    channels[rec.channel_id] = w.register_channel(
                        ch.topic,
                        ch.message_encoding,
                        schemas.get(ch.schema_id, 0),
                        dict(ch.metadata),
                    )
                w.add_message(
                    channels[rec.channel_id], rec.log_time, rec.data, rec.publish_time, rec.sequence
                )
                counts[ch.topic] = counts.get(ch.topic, 0) + 1
                last_ns = rec.log_time if last_ns is None else max(last_ns, rec.log_time)
                n += 1
        w.finish()
    report.messages, report.topics = n, counts
    report.last_time_s = None if last_ns is None else last_ns * 1e-9
    return report


DAMAGED_NAME = "log.damaged.mcap"


def salvage_run_dir(run_dir: str | Path, log_name: str = "log.mcap") -> tuple[SalvageReport, str]:
    """Recover the log of a killed or damaged run directory in place: keep the original as
    log.damaged.mcap, write every intact chunk into a new, indexed log, mark the manifest.
    Returns (report, outcome) with outcome ``intact`` (nothing done), ``empty`` (nothing could
    be recovered; nothing changed) or ``salvaged``."""
    run_dir = Path(run_dir)
    log, damaged = run_dir / log_name, run_dir / DAMAGED_NAME
    manifest = read_manifest(run_dir)  # unreadable: refused before anything is touched
    tmp = run_dir / ".log.salvage.tmp"
    try:
        report = salvage(log, tmp)
    except OSError as exc:  # a full disk: nothing changed, no temp file left
        tmp.unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror, str(tmp)) from None
    if report.complete and not report.chunks_bad:
        tmp.unlink()
        return report, "intact"
    if report.messages == 0:
        tmp.unlink()
        return report, "empty"
    log.replace(damaged)
    tmp.replace(log)
    manifest_file = run_dir / "manifest.json"
    if manifest.get("status") == "running":
        manifest["status"], manifest["reason"] = "killed", "the process ended without finishing"
    manifest["salvage"] = {
        "messages": report.messages,
        "chunks_ok": report.chunks_ok,
        "chunks_bad": report.chunks_bad,
        "stopped_at": report.stopped_at,
        "last_time_s": report.last_time_s,
        "original": damaged.name,
    }
    atomic_write_json(manifest_file, manifest)
    return report, "salvaged"
