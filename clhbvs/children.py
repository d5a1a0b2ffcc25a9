"""Worker processes that never outlive their parent, and a parent that hands SIGTERM on.

A pool worker calls ``die_with_parent()`` at start: a daemon thread exits the process as soon
as its parent is gone (re-parented: ``getppid`` changed), so a parent killed by any signal —
even SIGKILL — leaves no worker simulating on or blocked on a dead pipe. The parent wraps its
pool in ``TerminateAsInterrupt``: a SIGTERM is sent on to the workers (a worker in a run ends
it cleanly, "interrupted", as ``clhbvs run`` does) and raised in the parent as
KeyboardInterrupt, so Ctrl-C and SIGTERM take the same, tidy way out.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterable

POLL_S = 0.2
ORPHAN_EXIT = 128 + signal.SIGTERM  # as if terminated


def die_with_parent(parent: int, poll_s: float = POLL_S) -> None:
    """Exit this process (without clean-up: the parent is gone) when ``parent`` — the pid the
    parent passed down, not os.getppid() here, which may already be init's — is not its
    parent any more."""
    if os.getppid() != parent:  # the parent died while this worker was starting
        os._exit(ORPHAN_EXIT)

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent:
                os._exit(ORPHAN_EXIT)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def worker_init(parent: int) -> None:
    """A pool worker's first step (``initargs=(os.getpid(),)`` in the parent): the default
    SIGTERM (a forked worker would inherit the parent's forwarding handler), ``die_with_parent``."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent(parent)


class TerminateAsInterrupt:
    """Within the block (main thread only): SIGTERM → forwarded to ``pids()`` and raised here
    as KeyboardInterrupt. The previous handler is restored on exit."""

    def __init__(self, pids: Callable[[], Iterable[int]]):
        self.pids = pids
        self._old = None

    def _handler(self, signum, frame) -> None:
        for pid in self.pids():
            try:
                os.kill(pid, signal.SIGTERM)
            except (ProcessLookupError, PermissionError):
                pass
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    def __enter__(self) -> TerminateAsInterrupt:
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGTERM, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)


def pool_pids(pool) -> list[int]:
    """The worker pids of a ProcessPoolExecutor (none once it is shut down)."""
    procs = getattr(pool, "_processes", None) or {}
    return [p.pid for p in list(procs.values()) if p.pid is not None]
