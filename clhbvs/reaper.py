"""Ray's node processes end with the sweep that started them, even a SIGKILLed one.

Ray's fate sharing ends its raylet and GCS with the driver at once, but the raylet's own
children — its idle node agents — wait ≈ 40–60 s for a GCS that is gone before they exit. A
sweep that starts Ray starts this watcher too (``python -m clhbvs.reaper RAYLET_PID``, stdlib
only): it notes the raylet's descendants twice a second and, when its stdin ends without
``done`` (the sweep is gone), kills the ones still there, then exits. After a clean
``ray.shutdown()`` the sweep writes ``done`` and the watcher exits leaving all to Ray.
"""

from __future__ import annotations

import os
import select
import signal
import sys
from pathlib import Path

POLL_S = 0.5


def descendants(root: int) -> set[int]:
    """The live descendants of ``root`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text(encoding="ascii", errors="replace").rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    out, todo = set(), [root]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in out:
                out.add(child)
                todo.append(child)
    return out


def watch(root: int, stdin_fd: int = 0) -> None:
    seen: set[int] = set()
    while True:
        ready, _, _ = select.select([stdin_fd], [], [], POLL_S)
        seen |= descendants(root)
        if ready:
            data = os.read(stdin_fd, 64)
            if data.startswith(b"done"):
                return
            if not data:  # the sweep is gone
                break
    for pid in seen:
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a terminal's Ctrl-C is the sweep's to handle
    watch(int(sys.argv[1]))
