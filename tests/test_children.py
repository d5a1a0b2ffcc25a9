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
