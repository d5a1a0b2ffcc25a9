"""Worker processes that never outlive their parent, and a parent that hands SIGTERM on.

A pool worker calls ``worker_init(parent_pid)`` at start: a daemon thread exits the process as
soon as that parent is gone, so a parent killed by any signal — even SIGKILL — leaves no worker
simulating on or blocked on a dead pipe. The parent waits for its pool inside
``ForwardTermination`` with this module's ``as_completed``: a SIGTERM is sent on to the workers
(a worker in a run ends it cleanly, "interrupted", as ``clhbvs run`` does) and becomes a
KeyboardInterrupt in the parent at a safe point, so Ctrl-C and SIGTERM take the same way out;
``stop_workers`` then ends what is left of the pool.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable, Iterable
from contextlib import contextmanager
from typing import Any

POLL_S = 0.2
ORPHAN_EXIT = 128 + signal.SIGTERM  # as if terminated
PARENT_ENV = "CLHBVS_POOL_PARENT"  # a spawning parent's pid, for its workers' first import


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


@contextmanager
def spawning_workers():
    """While a pool spawns its workers: the parent's pid in their environment (PARENT_ENV), so
    that each watches it from its first import of clhbvs.cli (watch_parent_early), before the
    ≈ 1 s of imports that come ahead of the pool's initializer — even a worker whose parent
    died before it ran a line."""
    old = os.environ.get(PARENT_ENV)
    os.environ[PARENT_ENV] = str(os.getpid())
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(PARENT_ENV, None)
        else:
            os.environ[PARENT_ENV] = old


def watch_parent_early() -> None:
    """In a spawned worker: die_with_parent for the pid its parent left in PARENT_ENV, taken
    out of the environment so that the worker's own children do not inherit it."""
    pid = os.environ.pop(PARENT_ENV, "")
    if pid.isdigit():
        die_with_parent(int(pid))


_WATCHED: set[int] = set()  # the parents this process watches already (a reused Ray worker)


def die_with_parent_once(parent: int) -> None:
    """die_with_parent, once a process for a given parent (a Ray worker runs many tasks)."""
    if parent not in _WATCHED:
        _WATCHED.add(parent)
        die_with_parent(parent)


def worker_init(parent: int) -> None:
    """A pool worker's first step (``initargs=(os.getpid(),)`` in the parent): the default
    SIGTERM (a forked worker would inherit the parent's forwarding handler), ``die_with_parent``."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent(parent)


class ForwardTermination:
    """Within the block (main thread only): SIGTERM (and any other of ``signals``) is sent on
    to ``pids()`` and remembered in ``signal``; ``check`` — called by ``as_completed`` (below)
    — turns it into KeyboardInterrupt at a safe point, so no exception is raised inside the
    pool's own locking. The previous handlers are restored."""

    def __init__(
        self, pids: Callable[[], Iterable[int]], signals: tuple[int, ...] = (signal.SIGTERM,)
    ):
        self.pids = pids
        self.signals = signals
        self.signal: int | None = None
        self._old: dict[int, Any] = {}

    def _handler(self, signum, frame) -> None:
        self.signal = signum
        for pid in self.pids():
            _kill(pid, signal.SIGTERM)

    def __enter__(self) -> ForwardTermination:
        if threading.current_thread() is threading.main_thread():
            self._old = {sig: signal.signal(sig, self._handler) for sig in self.signals}
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}

    def reinstall(self) -> None:
        """Take the signals back inside the block (a library's start-up — Ray's — installed
        handlers of its own); the ones to restore at its end stay those from before it."""
        if self._old:
            for sig in self.signals:
                signal.signal(sig, self._handler)

    def check(self) -> None:
        if self.signal is not None:
            raise KeyboardInterrupt(f"signal {signal.Signals(self.signal).name}")


def hold_signals() -> ForwardTermination:
    """A block that no SIGINT or SIGTERM interrupts: they are remembered, and ``check()`` after
    the block raises KeyboardInterrupt. For spawning workers: an exception raised while the
    parent writes a spawned child's start-up data leaves the child to fail reading it
    ("EOFError: Ran out of input", a traceback on the shared stderr)."""
    return ForwardTermination(lambda: [], (signal.SIGINT, signal.SIGTERM))


def as_completed(futures, stop: ForwardTermination, poll_s: float = 0.1):
    """concurrent.futures.as_completed that raises KeyboardInterrupt once ``stop`` has seen a
    SIGTERM. It cancels nothing itself: a future cancelled from this thread while the pool's
    manager thread marks it broken raises InvalidStateError there (CPython 3.11), so the
    pending ones are cancelled by ``stop_workers``' shutdown, in the manager thread."""
    from concurrent.futures import FIRST_COMPLETED, wait

    pending = set(futures)
    while pending:
        done, pending = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
        for f in done:
            yield f
        stop.check()


def stop_workers(pool, timeout_s: float = 5.0) -> None:
    """After an interrupt: cancel what has not started, ask the workers to stop (SIGTERM: a
    run ends "interrupted"), kill those still there after ``timeout_s``, and wait for the
    pool's manager thread to close its pipes — else the interpreter's exit hook may write to a
    pipe that thread is closing (EBADF, a traceback at exit in CPython 3.11)."""
    pids = pool_pids(pool)
    manager = getattr(pool, "_executor_manager_thread", None)
    calls = getattr(pool, "_call_queue", None)
    if calls is not None:  # what it still holds is dropped: exit must not wait to feed it
        calls.cancel_join_thread()
    pool.shutdown(wait=False, cancel_futures=True)
    for pid in pids:
        _kill(pid, signal.SIGTERM)
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s and any(_running(p) for p in pids):
        time.sleep(0.05)
    for pid in pids:
        if _running(pid):
            _kill(pid, signal.SIGKILL)
    if manager is not None:
        manager.join(timeout_s)


def _kill(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def pool_pids(pool) -> list[int]:
    """The worker pids of a ProcessPoolExecutor (none once it is shut down)."""
    procs = getattr(pool, "_processes", None) or {}
    return [p.pid for p in list(procs.values()) if p.pid is not None]
