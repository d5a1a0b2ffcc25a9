"""``recording.rrd`` written by a process of its own, beside the run.

The recorder (rerun_log.py: importing rerun-sdk, the static scene, the columns, Rerun's
encoder) then costs the run's process only the rows it keeps (rerun_rows.py) and their pickling;
its work is done on another core, much of it while the run computes its metrics. A recorder
that fails costs the recording alone: the run, its log and metrics go on, and ``wait`` says why.

The child reads pickled messages from its stdin: first (path, cfg, setup, recording_id), then
lists of rows; end of input (the run finished, or died by any signal) closes the recording.
It ignores SIGINT and SIGTERM (its own session: a terminal's Ctrl-C goes to the run, which ends
the recording), so a stopped run still leaves a complete recording.
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from clhbvs.recording.records import Record
from clhbvs.recording.rerun_rows import Row, row_of
from clhbvs.recording.sink import Sink

SEND_EVERY_S = 1.0  # sim time between sends, once the child is ready
READY = b"r"
FLUSH_EVERY_S = 1.0


class RerunInChild(Sink):
    """The run's side: rows kept in memory until the child says it is ready, then sent once a
    simulated second (a pipe holds 64 KiB: sending before it reads would stall the run)."""

    def __init__(self, path: str | Path, cfg, setup, recording_id: str):
        self._err = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "clhbvs.recording.rerun_child"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._err,
            start_new_session=True,
        )
        self._rows: list[Row] = []
        self._ready = False
        self._next_send = 0.0
        self.failed = ""
        self._send((str(path), cfg, setup, recording_id))  # ≈ 8 kB: fits in the pipe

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
            self._rows.clear()

    def _child_ready(self) -> bool:
        if not self._ready:
            out = self.proc.stdout
            assert out is not None
            if select.select([out], [], [], 0)[0]:
                self._ready = os.read(out.fileno(), 1) == READY
                if not self._ready:  # end of its output: it has died
                    self.failed = "the recorder's process ended before it was ready"
        return self._ready

    def write(self, record: Record) -> None:
        if not self.failed:
            row = row_of(record)
            if row is not None:
                self._rows.append(row)

    def end_tick(self, t: float) -> None:
        if t >= self._next_send and self._rows and self._child_ready():
            self._send(self._rows)
            self._rows = []
            self._next_send = t + SEND_EVERY_S

    def close(self) -> None:
        """Send what is left and end the child's input; ``wait`` waits for the file."""
        if self._rows:
            self._send(self._rows)
            self._rows = []
        try:
            self.proc.stdin.close()  # type: ignore[union-attr]
        except OSError:
            pass

    def wait(self, timeout_s: float = 300.0) -> str:
        """'' once the recording is written, else why it is not (the child is killed after
        ``timeout_s``)."""
        try:
            code = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            return f"the recorder took more than {timeout_s:g} s and was stopped"
        finally:
            if self.proc.stdout is not None:
                self.proc.stdout.close()
        self._err.seek(0)
        lines = self._err.read().decode(errors="replace").strip().splitlines()
        self._err.close()
        if code != 0:  # its own last word says more than the broken pipe it left
            return f"the recorder failed (exit {code})" + (f": {lines[-1]}" if lines else "")
        return self.failed


def main() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    stdin = sys.stdin.buffer
    path, cfg, setup, recording_id = pickle.load(stdin)
    from clhbvs.recording.rerun_log import RerunRecorder  # the heavy import, after the start

    # columns sent as the rows come (once a wall-clock second), not all at the end: the run
    # then waits for little more than the last second's
    recorder = RerunRecorder(path, cfg, setup, recording_id, flush_every_s=FLUSH_EVERY_S)
    os.write(sys.stdout.fileno(), READY)
    while True:
        try:
            rows = pickle.load(stdin)
        except (EOFError, pickle.UnpicklingError):  # the end, or a run killed mid-send
            break
        for row in rows:
            recorder.add(row)
    recorder.close()  # flushed to the file and closed
    sys.stderr.flush()
    os._exit(0)  # the interpreter's teardown with rerun-sdk loaded takes 0.1 s, for nothing


if __name__ == "__main__":
    main()
