"""The run's MCAP writer (the mcap library's, with recording/mcap_writer.py's batched adds) set
beside foxglove-sdk's Rust writer on the same records: a run's log.mcap read back and written
again by each, chunked at the same messages (a simulated second each, as McapLog flushes).

    python -m clhbvs.bench_writers RUN_DIR [REPEATS]

Prints, for each writer: wall and CPU time (all threads) to write the whole log, medians of
REPEATS (5); the file's size and chunks; whether two writes give the same bytes; whether the
mcap library reads every message back (topic, log time, bytes) with its CRCs checked; and what
a process SIGKILLed after writing half the log leaves readable (recording/salvage.py's scan).
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mcap.reader import breakup_chunk, make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType

from clhbvs.recording.mcap_writer import FastWriter
from clhbvs.recording.salvage import scan

WRITERS = ("mcap (Python) + clhbvs add_many", "foxglove-sdk 0.30 (Rust)")


def read_back(path: Path) -> dict:
    """The log's schemas, channels, metadata and messages in file order, each chunk's
    messages a group (McapLog ends a chunk once a simulated second)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    groups: list[list[tuple[int, int, bytes]]] = []
    metadata: list[tuple[str, dict[str, str]]] = []
    with open(path, "rb") as f:
        for record in StreamReader(f, emit_chunks=True).records:
            inner = breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk) else []
            group = []
            for r in [record, *inner]:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                elif isinstance(r, Channel):
                    channels[r.id] = r
                elif isinstance(r, Message):
                    group.append((r.channel_id, r.log_time, r.data))
                elif isinstance(r, Metadata):
                    metadata.append((r.name, dict(r.metadata)))
            if group:
                groups.append(group)
    specs = {
        c.id: (c.topic, c.message_encoding, schemas[c.schema_id], dict(c.metadata))
        for c in channels.values()
    }
    return {"channels": specs, "groups": groups, "metadata": metadata}


def write_python(path: Path, log: dict, stop_after: int | None = None) -> None:
    """The log through the run's writer; ``stop_after``: return after that many chunks,
    each flushed, the file unfinished (write_foxglove's likewise)."""
    with open(path, "wb") as f:
        w = FastWriter(f, chunk_size=1024 * 1024, compression=CompressionType.ZSTD)
        w.start(profile="", library="bench")
        ids = {}
        for cid, (topic, enc, schema, meta) in log["channels"].items():
            sid = w.register_schema(schema.name, schema.encoding, schema.data)
            ids[cid] = w.register_channel(topic, enc, sid, meta)
        seq = dict.fromkeys(ids, 0)
        for k, group in enumerate(log["groups"]):
            chans, times, datas, seqs = [], [], [], []
            for cid, t, data in group:
                chans.append(ids[cid])
                times.append(t)
                datas.append(data)
                seqs.append(seq[cid])
                seq[cid] += 1
            w.add_many(chans, times, datas, seqs)
            w.flush()
            if stop_after is not None and k + 1 == stop_after:
                return
        for name, meta in log["metadata"]:
            w.add_metadata(name, meta)
        w.finish()


def write_foxglove(path: Path, log: dict, stop_after: int | None = None) -> None:
    import foxglove
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    ctx = foxglove.Context()
    options = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=1024 * 1024)
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=ctx, writer_options=options)
    channels = {
        cid: foxglove.Channel(
            topic,
            message_encoding=enc,
            schema=foxglove.Schema(name=s.name, encoding=s.encoding, data=s.data),
            metadata=meta,
            context=ctx,
        )
        for cid, (topic, enc, s, meta) in log["channels"].items()
    }
    for k, group in enumerate(log["groups"]):
        for cid, t, data in group:
            channels[cid].log(data, log_time=t)
        writer.flush()
        if stop_after is not None and k + 1 == stop_after:
            return  # the caller is killed here, the writer open
    for name, meta in log["metadata"]:
        writer.write_metadata(name, meta)
    writer.close()


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        return [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages()]


def _chunks(path: Path) -> int:
    with open(path, "rb") as f:
        return sum(isinstance(r, Chunk) for r in StreamReader(f, emit_chunks=True).records)


def _killed(run_dir: Path, writer: str, out: Path, half: int) -> dict:
    """SIGKILL a process that has written ``half`` chunks' messages (each flushed)."""
    code = (
        "import sys, time; from pathlib import Path; import clhbvs.bench_writers as b\n"
        "log = b.read_back(Path(sys.argv[1]) / 'log.mcap'); half = int(sys.argv[4])\n"
        "if sys.argv[2] == '0':\n"
        "    b.write_python(Path(sys.argv[3]), log, half)\n"
        "else:\n"
        "    b.write_foxglove(Path(sys.argv[3]), log, half)\n"
        "print('ready', flush=True); time.sleep(60)\n"
    )
    argv = [sys.executable, "-c", code, str(run_dir), writer, str(out), str(half)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        if line.strip() != "ready":
            raise RuntimeError(f"the writer process did not get ready: {line!r}")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    records, messages = scan(out), 0
    try:
        while True:
            messages += isinstance(next(records), Message)
    except StopIteration as done:
        report = done.value
    return {"messages": messages, "chunks": report.chunks_ok}


def measure(run_dir: Path, repeats: int = 5, label: str | None = None) -> dict:
    """Every figure of the module's docstring (``label``: the run's name in the result)."""
    print("MCAP writers side by side …", file=sys.stderr, flush=True)
    log = read_back(run_dir / "log.mcap")
    truth = _messages(run_dir / "log.mcap")
    writers = {WRITERS[0]: write_python, WRITERS[1]: write_foxglove}
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        walls: dict[str, list[float]] = {k: [] for k in writers}
        cpus: dict[str, list[float]] = {k: [] for k in writers}
        for i in range(repeats):  # alternating, so a drifting machine slows both alike
            for k, write in writers.items():
                path = Path(tmp) / f"{WRITERS.index(k)}-{i}.mcap"
                t0, c0 = time.perf_counter(), time.process_time()
                write(path, log)
                walls[k].append(time.perf_counter() - t0)
                cpus[k].append(time.process_time() - c0)
        half = len(log["groups"]) // 2
        for j, k in enumerate(writers):
            a, b = (Path(tmp) / f"{j}-{i}.mcap" for i in (0, 1))
            killed = _killed(run_dir, str(j), Path(tmp) / f"killed-{j}.mcap", half)
            out[k] = {
                "wall_s_median": statistics.median(walls[k]),
                "cpu_s_median": statistics.median(cpus[k]),
                "bytes": a.stat().st_size,
                "chunks": _chunks(a),
                "same_bytes_twice": a.read_bytes() == b.read_bytes(),
                "reads_back_every_message": _messages(a) == truth,
                "killed_after_half": killed,
            }
    return {
        "run": label or str(run_dir),
        "messages": len(truth),
        "chunks_written_before_the_kill": half,
        "messages_before_the_kill": sum(len(g) for g in log["groups"][:half]),
        "repeats": repeats,
        "writers": out,
    }


def print_report(r: dict) -> None:
    print(
        f"{r['run']}: {r['messages']} messages; SIGKILL after {r['chunks_written_before_the_kill']}"
        f" chunks ({r['messages_before_the_kill']} messages); medians of {r['repeats']}"
    )
    for k, w in r["writers"].items():
        kill = w["killed_after_half"]
        print(
            f"  {k:34s} wall {1e3 * w['wall_s_median']:6.1f} ms, CPU {1e3 * w['cpu_s_median']:6.1f}"
            f" ms, {w['bytes'] / 2**20:5.2f} MiB in {w['chunks']} chunks, same bytes twice: "
            f"{w['same_bytes_twice']}, reads back: {w['reads_back_every_message']}, after "
            f"SIGKILL: {kill['messages']} messages in {kill['chunks']} chunks"
        )


def main(argv: list[str]) -> None:
    if not argv or not (Path(argv[0]) / "log.mcap").is_file():
        print("usage: python -m clhbvs.bench_writers RUN_DIR [REPEATS]", file=sys.stderr)
        raise SystemExit(2)
    given = argv[1] if len(argv) > 1 else "5"
    repeats = int(given) if given.isdigit() else 0
    if repeats < 2:
        print(f"REPEATS: {argv[1]!r} is not a whole number ≥ 2 (the bytes are compared between "
              "two writes)", file=sys.stderr)  # fmt: skip
        raise SystemExit(2)
    result = measure(Path(argv[0]), repeats)
    print_report(result)
    print(json.dumps(result, indent=2), file=sys.stderr if os.isatty(1) else sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1:])
