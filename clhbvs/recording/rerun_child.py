"""``recording.rrd`` written by a process of its own, beside the run.

The recorder (rerun_log.py: importing rerun-sdk, the static scene, the columns, Rerun's
encoder) then costs the run's process only the piping of the MCAP log's messages, which the log
has encoded anyway (McapLog's ``tee``): the child decodes them into the recorder's rows
(rerun_rows.py), on another core, and finishes the file while the run computes its metrics. A
recorder that fails costs the recording alone: the run, its log and metrics go on, and ``wait``
says why.

The child reads pickles from its stdin: first (targets, cfg, setup, recording_id), then lists
of (topic, log time ns, bytes); end of input (the run finished, or died by any signal) closes
the recording. A target is the file, or a live stream to a gRPC server: `clhbvs run --live`
gives one process both (the messages decoded once, rerun-sdk imported once: on two cores a
second process made the run compete for the CPU, and `--live` cost it a third of its wall
time). A target that fails is dropped and the others go on; as each is closed (the file
first) the child writes on its stdout a line
``<target>\t<why it failed, or nothing>``, so the run knows the file is complete before it
waits for a stream, which a viewer that went away may hold up.
It ignores SIGINT and SIGTERM (its own session: a terminal's Ctrl-C goes to the run, which ends
the recording), so a stopped run still leaves a complete recording.
"""

from __future__ import annotations

import os
import pickle
import re
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from clhbvs.recording import topics
from clhbvs.recording.records import Event, Image
from clhbvs.recording.rerun_rows import TICK_KEPT, TRUTH_KEPT, Row
from clhbvs.recording.schema import TICK_FIELDS, TRUTH_FIELDS
from clhbvs.recording.sink import Sink

READY = b"r"
_ANSI = re.compile(r"\x1b\[[0-9;]*m")  # rerun-sdk colours its log lines
# columns sent as the rows come (once a wall-clock second), not all at the end: the run then
# waits for little more than the last second's
FLUSH_EVERY_S = 1.0
DATA_DONE = "data done"  # every message sent: the child finishes the data (then the metrics)
WAIT_MAX_S = 3600.0


class Stream(NamedTuple):
    """A live stream beside the file: to the gRPC server ``connect``, sent every
    ``flush_every_s`` of wall time, given ``close_timeout_s`` at the end; ``gone()``: why its
    viewer is gone ('' while it is there), so that nobody waits for it."""

    connect: str
    flush_every_s: float
    close_timeout_s: float
    gone: Callable[[], str] | None = None


class RerunInChild(Sink):
    """The run's side: ``take`` is the MCAP log's tee (it is given every message the log
    adds, once a flush); they are kept until the child says it is ready, then sent as they
    come (a pipe holds 64 KiB: sending before it reads would stall the run)."""

    def __init__(
        self,
        path: str | Path | None,
        cfg,
        setup,
        recording_id: str,
        connect: str | None = None,
        flush_every_s: float = FLUSH_EVERY_S,
        close_timeout_s: float = float("inf"),
        gone=None,
        stream: Stream | None = None,
    ):
        """To the file ``path``, or streamed to the gRPC server ``connect`` (a live view);
        ``flush_every_s`` and ``close_timeout_s`` as RerunRecorder's; ``gone()``: why what it
        streams to is gone ('' while it is there), so that ``wait`` need not wait for it.
        ``stream``: a live stream beside the file, by the same process (``wait_file`` then
        ``wait``)."""
        targets = [(None if path is None else str(path), connect, flush_every_s, close_timeout_s)]
        if stream is not None:
            targets.append((None, stream.connect, stream.flush_every_s, stream.close_timeout_s))
            gone, close_timeout_s = stream.gone, max(close_timeout_s, stream.close_timeout_s)
        self.gone = gone
        self._err = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "clhbvs.recording.rerun_child"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._err,
            start_new_session=True,
        )
        self._messages: list[tuple[str, int, bytes]] = []
        self._ready = False
        self._out = b""  # the child's stdout after READY, not yet a whole line
        self.statuses: dict[int, str] = {}  # target → why it failed ('' once it is complete)
        self._waited: str | None = None  # what wait said
        self.failed = ""
        self.close_timeout_s = close_timeout_s
        self._send((targets, cfg, setup, recording_id))  # ≈ 8 kB: fits in the pipe

    def _send(self, obj) -> None:
        if self.failed:
            return
        stdin = self.proc.stdin
        assert stdin is not None
        try:
            pickle.dump(obj, stdin, protocol=pickle.HIGHEST_PROTOCOL)
            stdin.flush()
        except (BrokenPipeError, OSError) as exc:
            self.failed = f"the recorder's process is gone ({exc})"
            self._messages.clear()

    def _child_ready(self) -> bool:
        if not self._ready:
            out = self.proc.stdout
            assert out is not None
            if select.select([out], [], [], 0)[0]:
                self._ready = os.read(out.fileno(), 1) == READY
                if not self._ready:  # end of its output: it has died
                    self.failed = "the recorder's process ended before it was ready"
        return self._ready

    def _read_statuses(self, timeout_s: float) -> bool:
        """Take in the targets' lines the child has written (waiting up to ``timeout_s`` for
        some); False at the end of its output."""
        out = self.proc.stdout
        assert out is not None
        if not select.select([out], [], [], timeout_s)[0]:
            return True
        data = os.read(out.fileno(), 4096)
        if not data:
            return False
        if not self._ready and data[:1] == READY:  # not read by take (no message yet)
            self._ready, data = True, data[1:]
        self._out += data
        *lines, self._out = self._out.split(b"\n")
        for line in lines:
            target, _, why = line.decode(errors="replace").partition("\t")
            self.statuses[int(target)] = why
        return True

    def take(self, messages: list[tuple[str, int, bytes]]) -> None:
        """(topic, log time ns, bytes) of the log's messages, in the log's order."""
        if self.failed:
            return
        self._messages += messages
        if self._child_ready():
            self._send(self._messages)
            self._messages = []

    def close(self) -> None:
        """Send what is left (after the log's close, which hands on its last messages) and
        say that the data is complete: the child finishes it while the run computes its
        metrics; ``finish`` then hands it those and ends its input."""
        if self._messages:
            self._send(self._messages)
            self._messages = []
        self._send(DATA_DONE)

    def finish(self, metrics: dict | None = None) -> None:
        """The run's metrics for the results panel (None: none), then the end of the child's
        input; ``wait`` waits for the file."""
        if metrics is not None:
            self._send({"metrics": metrics})
        try:
            self.proc.stdin.close()  # type: ignore[union-attr]
        except OSError:
            pass

    def wait_file(self, timeout_s: float = WAIT_MAX_S) -> str:
        """'' once the file (the first target) is complete, else why not; the child may go on
        with a stream (``wait``). Its input is ended first (if ``finish`` was not called)."""
        self.finish()
        t_end = time.monotonic() + timeout_s
        while 0 not in self.statuses and time.monotonic() < t_end:
            if not self._read_statuses(min(0.5, max(t_end - time.monotonic(), 0.0))):
                break  # the child has ended (or died): wait says why
        if 0 in self.statuses:
            return self.statuses[0]
        return self.wait() or "the recorder ended before the file was complete"

    def wait(self, timeout_s: float | None = None) -> str:
        """'' once the recording is written, else why it is not (the child is killed after
        ``timeout_s``, by default the close timeout and a minute, or as soon as ``gone()``
        says what it sends to is gone: a live viewer that exited). With a stream beside the
        file: the stream's."""
        if self._waited is not None:
            return self._waited
        self._waited = self._wait(timeout_s)
        return self._waited

    def _wait(self, timeout_s: float | None) -> str:
        gone = self.gone
        if timeout_s is None:
            timeout_s = min(self.close_timeout_s + 60.0, WAIT_MAX_S)
        self.finish()  # its input ends (if finish was not called)
        t_end = time.monotonic() + timeout_s
        try:
            while True:
                try:
                    code = self.proc.wait(min(0.5, max(t_end - time.monotonic(), 0.0)))
                    break
                except subprocess.TimeoutExpired:
                    if gone is not None and (why := gone()):
                        self.proc.kill()
                        self.proc.wait()
                        return f"stopped: {why}"
                    if time.monotonic() >= t_end:
                        self.proc.kill()
                        self.proc.wait()
                        return f"the recorder took more than {timeout_s:g} s and was stopped"
            while self._read_statuses(0):
                pass
        finally:
            if self.proc.stdout is not None:
                self.proc.stdout.close()
        self._err.seek(0)
        text = _ANSI.sub("", self._err.read().decode(errors="replace"))
        lines = text.strip().splitlines()
        self._err.close()
        last = max(self.statuses, default=None)
        if last is not None and (last > 0 or self.statuses[last]):
            return self.statuses[last]  # the stream's (or the one target's failure)
        if code != 0:  # its own last word says more than the broken pipe it left
            return f"the recorder failed (exit {code})" + (f": {lines[-1]}" if lines else "")
        return self.failed


def tee(recorders: list) -> Callable[[list[tuple[str, int, bytes]]], None] | None:
    """McapLog's ``tee`` handing every message on to each of ``recorders`` (anything with a
    ``take``: RerunInChild, foxglove_live.FoxgloveLive; None: none)."""
    if not recorders:
        return None

    def give(messages: list[tuple[str, int, bytes]]) -> None:
        for recorder in recorders:
            recorder.take(messages)

    return give


class _Decoder:
    """The log's messages back into the recorder's rows (rerun_rows.py), in the child."""

    def __init__(self):
        from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

        from clhbvs.recording.protobuf_schema import message_classes

        classes = message_classes()
        self.tick = (classes["Tick"].FromString, _fields(TICK_KEPT, TICK_FIELDS))
        self.truth = (classes["GroundTruth"].FromString, _fields(TRUTH_KEPT, TRUTH_FIELDS))
        self.event = classes["Event"].FromString
        self.tf, self.image = FrameTransforms.FromString, CompressedImage.FromString

    def row(self, topic: str, ns: int, data: bytes) -> Row | None:
        if topic == topics.TICK or topic == topics.GROUND_TRUTH:
            parse, fields = self.tick if topic == topics.TICK else self.truth
            msg = parse(data)
            values = tuple(list(getattr(msg, k)) if n else getattr(msg, k) for k, n in fields)
            return ("tick" if topic == topics.TICK else "truth", values)
        if topic == topics.TF:
            frames = tuple(
                (
                    f.child_frame_id,
                    (f.translation.x, f.translation.y, f.translation.z),
                    (f.rotation.x, f.rotation.y, f.rotation.z, f.rotation.w),
                )
                for f in self.tf(data).transforms
            )
            return ("tf", ns * 1e-9, frames)
        if topic == topics.EVENTS:
            e = self.event(data)
            return ("record", Event(e.t, e.event, e.detail))
        if topic == topics.CAMERA_IMAGE:
            image = self.image(data)
            return ("record", Image(ns * 1e-9, image.data, image.format))
        return None  # the calibration and the tag's pose: not recorded


def _fields(kept: tuple[str, ...], table: dict) -> tuple[tuple[str, int], ...]:
    return tuple((k, table[k][0]) for k in kept)


def _open(targets: list, cfg, setup, recording_id: str) -> tuple[list, dict[int, str]]:
    """A RerunRecorder a target (None where it failed) and why each failed."""
    from clhbvs.recording.rerun_log import RerunRecorder  # the heavy import, after the start

    recorders: list = []
    failed: dict[int, str] = {}
    for i, (path, connect, flush_every_s, close_timeout_s) in enumerate(targets):
        try:
            recorders.append(
                RerunRecorder(
                    path, cfg, setup, recording_id, connect, flush_every_s, close_timeout_s
                )
            )
        except Exception as exc:
            recorders.append(None)
            failed[i] = _failure(exc)
    return recorders, failed


def _each(recorders: list, failed: dict[int, str], method: str, *args) -> None:
    """``method(*args)`` of every target's recorder; one that fails is dropped, the rest go on."""
    for i, recorder in enumerate(recorders):
        if recorder is not None and i not in failed:
            try:
                getattr(recorder, method)(*args)
            except Exception as exc:
                failed[i] = _failure(exc)


def _failure(exc: Exception) -> str:
    return f"the recorder failed ({type(exc).__name__}: {exc})"


def main() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    stdin = sys.stdin.buffer
    targets, cfg, setup, recording_id = pickle.load(stdin)
    recorders, failed = _open(targets, cfg, setup, recording_id)
    decoder = _Decoder()
    os.write(sys.stdout.fileno(), READY)

    while True:
        try:
            messages = pickle.load(stdin)
        except (EOFError, pickle.UnpicklingError):  # the end, or a run killed mid-send
            break
        if messages == DATA_DONE:
            _each(recorders, failed, "end_data")  # while the run computes its metrics
            continue
        if isinstance(messages, dict):
            _each(recorders, failed, "results", messages["metrics"])
            continue
        for message in messages:
            row = decoder.row(*message)
            if row is not None:
                _each(recorders, failed, "add", row)
    streamed = False
    for i, recorder in enumerate(recorders):  # the file first: complete before any stream
        if recorder is not None and i not in failed:
            try:
                recorder.close()  # flushed to the file (or sent) and closed
                streamed = streamed or recorder.connect is not None
            except Exception as exc:  # a viewer that is not there: its time-out
                failed[i] = _failure(exc)
        why = failed.get(i, "").replace("\n", " ")
        os.write(sys.stdout.fileno(), f"{i}\t{why}\n".encode())
    code = 1 if failed else 0
    for why in failed.values():
        print(why, file=sys.stderr)
    sys.stderr.flush()
    if streamed:
        # a stream: flushed is not yet delivered; rerun-sdk's own teardown sends what its
        # gRPC client still holds (ended at once, a loaded machine's viewer received nothing)
        sys.exit(code)
    # a file is complete once flushed: the interpreter's teardown with rerun-sdk loaded takes
    # 0.1 s; after a failed flush rerun-sdk would try once more for its whole time-out
    os._exit(code)


if __name__ == "__main__":
    main()
