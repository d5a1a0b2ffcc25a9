"""The pool hand-off of clhbvs.children: after a SIGTERM the caller's thread cancels nothing
(CPython 3.11's pool manager raises InvalidStateError on a future cancelled under it) and
``stop_workers`` returns only once the pool's manager thread has closed its pipes (else the
interpreter's exit hook writes to a closing pipe: EBADF)."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor

import pytest

from clhbvs.children import ForwardTermination, as_completed, pool_pids, stop_workers, worker_init


def test_an_interrupted_pool_is_resolved_by_its_own_thread_and_leaves_nothing_running():
    raised: list[BaseException] = []
    old_hook = threading.excepthook
    threading.excepthook = lambda args: raised.append(args.exc_value)
    try:
        ctx = mp.get_context("fork")
        pool = ProcessPoolExecutor(2, ctx, initializer=worker_init, initargs=(os.getpid(),))
        futures = [pool.submit(time.sleep, 60) for _ in range(6)]
        while len(pool_pids(pool)) < 2:
            time.sleep(0.01)
        pids, manager = pool_pids(pool), pool._executor_manager_thread
        stop = ForwardTermination(lambda: [])
        stop.signal = signal.SIGTERM  # as the handler records a SIGTERM
        with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
            list(as_completed(futures, stop))
        assert not any(f.cancelled() for f in futures)  # the caller's thread cancelled nothing
        stop_workers(pool, timeout_s=10.0)
        assert manager is not None and not manager.is_alive()
        assert all(f.done() for f in futures)  # cancelled, or failed: the pool is broken
        assert not any(os.path.exists(f"/proc/{p}") for p in pids)  # reaped, not zombies
    finally:
        threading.excepthook = old_hook
    assert raised == []


SPAWN_UNDER_SIGTERM = """
import os, signal, sys
from multiprocessing import util
from clhbvs.sweep import run as sweep_run

def _exit_130(signum, frame):
    raise SystemExit(130)  # the CLI's handler outside a command's own

signal.signal(signal.SIGTERM, _exit_130)
spawn = util.spawnv_passfds

def spawn_then_signal(path, args, fds):
    pid = spawn(path, args, fds)
    if any("spawn_main" in str(a) for a in args):  # a worker (not the resource tracker)
        os.kill(os.getpid(), signal.SIGTERM)  # lands before its start-up data is written
    return pid

util.spawnv_passfds = spawn_then_signal
try:
    sweep_run._start_pool(2)
except KeyboardInterrupt as exc:
    print("interrupted:", exc, flush=True)
    sys.exit(3)
"""


def test_a_signal_while_a_worker_is_spawned_waits_until_it_has_its_start_up_data():
    """A SIGTERM between spawning a sweep worker and writing its start-up data used to leave the
    child "EOFError: Ran out of input" (a traceback on the sweep's stderr). Now the signal is
    held: the pool starts, then stops (KeyboardInterrupt), and no child prints anything."""
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-c", SPAWN_UNDER_SIGTERM],
        capture_output=True,
        text=True,
        timeout=120,
        start_new_session=True,
    )
    assert proc.returncode == 3, (proc.returncode, proc.stderr)
    assert proc.stdout.strip() == "interrupted: signal SIGTERM"
    assert proc.stderr == ""


WORKER_SCRIPT = """
import os, signal, sys, time
import clhbvs.cli  # what the console script's module imports (a spawned worker re-imports it)
import multiprocessing as mp


class Hook:
    def __set_name__(self, owner, name):  # where numpy's import met the SIGTERM
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(2)


def child():
    class C:
        x = Hook()
    print("survived", flush=True)


if __name__ == "__main__":
    assert signal.getsignal(signal.SIGTERM).__name__ == "_exit_130"  # the command's own
    p = mp.get_context("spawn").Process(target=child)
    p.start()
    p.join()
    print("exitcode", p.exitcode, flush=True)
"""


def test_a_worker_stopped_while_it_starts_ends_without_a_traceback(tmp_path):
    """A SIGTERM landing inside an import of a spawned worker (inside a class body's
    __set_name__, as numpy's import met it under load): the worker exits 130 at once, and the
    shared stderr gets no traceback (a raised SystemExit there became a RuntimeError's)."""
    import subprocess
    import sys

    script = tmp_path / "main.py"
    script.write_text(WORKER_SCRIPT)
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["exitcode", "130"], res.stdout
    assert "Traceback" not in res.stderr, res.stderr
