"""Who owns a run directory: an advisory lock (flock) on the directory itself, held by the run
for its whole life and by the commands that write into a finished one (salvage, metrics, plot).
The kernel releases it with its holder, even killed, so a killed run's directory is free for
``clhbvs salvage``. No file is added to the directory; the holder is found in /proc/locks."""

from __future__ import annotations

import fcntl
import os
from contextlib import contextmanager
from pathlib import Path


class RunInUse(ValueError):
    """Another process owns the run directory (the message names it)."""


def _holder(fd: int) -> str:
    """The pid and command line of the process holding the directory's lock ('' unknown)."""
    st = os.fstat(fd)
    inode = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    try:
        with open("/proc/locks", encoding="ascii", errors="replace") as f:
            for line in f:
                parts = line.split()
                if len(parts) > 5 and parts[1] == "FLOCK" and parts[5] == inode:
                    pid = parts[4]
                    cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
                    return f"pid {pid}: {cmd.decode(errors='replace').strip()[:200]}"
    except OSError:
        pass
    return ""


def _lock(fd: int) -> str:
    """'' once this process holds the lock (until ``fd`` is closed), else who holds it."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return ""
    except BlockingIOError:
        return _holder(fd) or "another process"


@contextmanager
def own_run(run_dir: str | Path, what: str):
    """Exclusive ownership of ``run_dir`` while the block runs; RunInUse if another process
    owns it (``what``: the command refused, for its message)."""
    fd = os.open(run_dir, os.O_RDONLY | os.O_DIRECTORY)
    try:
        if who := _lock(fd):
            raise RunInUse(f"{run_dir}: in use by {who}; run {what} again once that has ended")
        yield
    finally:
        os.close(fd)


def owner(run_dir: str | Path) -> str:
    """'' when no process owns ``run_dir``, else who does."""
    fd = os.open(run_dir, os.O_RDONLY | os.O_DIRECTORY)
    try:
        return _lock(fd)
    finally:
        os.close(fd)
