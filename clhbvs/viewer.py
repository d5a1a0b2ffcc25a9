"""Rerun's viewers for a run: the native one where there is a display, the web one anywhere,
and a live server that a running simulation streams into (``clhbvs run --live``).

``serve_web`` serves a recording to Rerun's web viewer from this machine, on 127.0.0.1 only
(reach it from elsewhere through an SSH tunnel): a small HTTP server hands out the .rrd file
(with the CORS header the viewer's page needs), and ``rerun --serve-web`` serves the viewer,
which is told the file's URL. Neither outlives this process.
"""

from __future__ import annotations

import ctypes
import errno
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

HOST = "127.0.0.1"
READY_S = 30.0  # the viewer binary starts in ≈ 1 s; a slow machine gets 30


class PortTaken(Exception):
    pass


class ViewerDied(Exception):
    pass


def rerun_binary() -> str:
    """The viewer binary itself: the ``rerun`` on PATH from pip is a Python wrapper that runs it
    as its child, which a signal to the wrapper would orphan."""
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).with_name("rerun")
        if binary.is_file():
            return str(binary)
    except ImportError:
        pass
    return shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))


DEFAULT_PORT = 9090  # the commands' web viewer: Rerun's own default; what it shows on 9091


def port_pair(port: int | None) -> tuple[int, int]:
    """(the web viewer's port, the port of what it shows): ``port`` and the next one, each
    checked (PortTaken), so that one SSH tunnel command always works; None: two free ones."""
    if port is None:
        return free_port(), free_port()
    for p in (port, port + 1):
        check_port(p)
    return port, port + 1


def free_pair() -> int:
    """A port whose next port is free too (for port_pair)."""
    for _ in range(100):
        port = free_port()
        try:
            port_pair(port)
            return port
        except PortTaken:
            continue
    raise PortTaken("no two adjacent free ports found")


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def check_port(port: int) -> None:
    """PortTaken if something listens on HOST:port (a port in TIME_WAIT is free: servers
    bind with SO_REUSEADDR, Rust's and Python's alike)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((HOST, port))
        except OSError as exc:
            if exc.errno in (errno.EADDRINUSE, errno.EACCES):
                raise PortTaken(f"port {port} on {HOST} is taken") from None
            raise


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """PR_SET_PDEATHSIG: the kernel sends SIGTERM to the child when its parent dies."""
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)


class _FileHandler(SimpleHTTPRequestHandler):
    """The files named (``only``; None: the directory's regular files), to requests whose Host
    is this server (a page elsewhere that rebinds a name to 127.0.0.1 is refused), with CORS for
    ``origin`` alone (the viewer's page), no listings, no symlinks."""

    only: frozenset[str] | None = None
    origin = "*"
    extra: dict[str, Path] = {}  # name → a file elsewhere, served too

    def translate_path(self, path: str) -> str:
        name = path.split("?", 1)[0].lstrip("/")
        return str(self.extra[name]) if name in self.extra else super().translate_path(path)

    def _allowed(self) -> bool:
        port = self.server.server_address[1]  # type: ignore[index]  # an (host, port) pair
        if self.headers.get("Host", "") not in (f"{HOST}:{port}", f"localhost:{port}"):
            self.send_error(403, "not this host")
            return False
        name = self.path.split("?", 1)[0].lstrip("/")
        if name in self.extra:
            return True
        path = Path(self.directory) / name
        if (
            "/" in name
            or (self.only is not None and name not in self.only)
            or path.is_symlink()
            or not path.is_file()
        ):
            self.send_error(404)
            return False
        return True

    def do_GET(self) -> None:
        if self._allowed():
            super().do_GET()

    def do_HEAD(self) -> None:
        if self._allowed():
            super().do_HEAD()

    def end_headers(self) -> None:
        self.send_header("Access-Control-Allow-Origin", self.origin)
        super().end_headers()

    def log_message(self, *args) -> None:  # quiet: the command prints what matters
        pass


@contextmanager
def serve_file(directory: Path, port: int | None = None, only=None, origin: str = "*", extra=None):
    """An HTTP server of ``directory``'s files (``only``: those names alone; ``extra``: name →
    a file elsewhere, served too) on HOST (a free port unless given), CORS for ``origin`` → its
    port."""
    fields = {
        "only": None if only is None else frozenset(only),
        "origin": origin,
        "extra": dict(extra or {}),
    }
    handler_class = type("_Files", (_FileHandler,), fields)
    handler = partial(handler_class, directory=str(directory))
    server = ThreadingHTTPServer((HOST, port or 0), handler)
    thread = threading.Thread(target=server.serve_forever, name="rrd-server", daemon=True)
    thread.start()
    try:
        yield server.server_address[1]
    finally:
        server.shutdown()
        server.server_close()


@dataclass(frozen=True)
class Served:
    """A viewer being served: its process, its page's port and the port of what it shows (the
    .rrd file or the gRPC server), ``url`` to open, ``data_url`` of what it shows."""

    proc: subprocess.Popen
    viewer_port: int
    data_port: int
    url: str
    data_url: str

    def tunnel_hint(self) -> str:
        v, d = self.viewer_port, self.data_port
        return f"ssh -L {v}:{HOST}:{v} -L {d}:{HOST}:{d} <this machine>"


@contextmanager
def _viewer_process(args: list[str], viewer_port: int):
    """``rerun --serve-web`` on HOST with ``args`` → its process once its page answers; it dies
    with this process (PR_SET_PDEATHSIG) and is stopped on leaving."""
    cmd = [rerun_binary(), "--serve-web", "--bind", HOST, "--web-viewer-port", str(viewer_port)]
    proc = subprocess.Popen(
        [*cmd, *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
        preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
    )
    try:
        _wait_ready(proc, viewer_port)
        yield proc
    finally:
        stop(proc)


@contextmanager
def serve_web(rrd: Path, port: int | None = None, blueprint: Path | None = None):
    """Serve ``rrd`` to Rerun's web viewer on HOST → Served once its page answers; the viewer
    on ``port``, the file (and the ``blueprint`` file, which the page loads after it) on the
    next (port_pair). PortTaken if either is taken; ViewerDied if the viewer exits first."""
    viewer_port, file_port = port_pair(port)
    origin = f"http://{HOST}:{viewer_port}"  # the viewer's page alone may fetch the recording
    extra = {} if blueprint is None else {blueprint.name: blueprint}
    with serve_file(rrd.parent, file_port, {rrd.name}, origin, extra) as file_port:
        file_url = f"http://{HOST}:{file_port}/{rrd.name}"
        with _viewer_process([file_url], viewer_port) as proc:
            url = f"http://{HOST}:{viewer_port}/?url={file_url}"
            if blueprint is not None:
                url += f"&url=http://{HOST}:{file_port}/{blueprint.name}"
            yield Served(proc, viewer_port, file_port, url, file_url)


@contextmanager
def serve_live(port: int | None = None):
    """Rerun's gRPC server and web viewer on HOST, for a run to stream into (``data_url``) →
    Served once the page answers. ``port``: the web viewer's, the gRPC server's the next one
    (port_pair; PortTaken if either is taken)."""
    viewer_port, grpc_port = port_pair(port)
    with _viewer_process(["--port", str(grpc_port)], viewer_port) as proc:
        grpc_url = f"rerun+http://{HOST}:{grpc_port}/proxy"
        url = f"http://{HOST}:{viewer_port}/?url=rerun%2Bhttp://{HOST}:{grpc_port}/proxy"
        yield Served(proc, viewer_port, grpc_port, url, grpc_url)


def _wait_ready(proc: subprocess.Popen, port: int) -> None:
    t_end = time.monotonic() + READY_S
    while time.monotonic() < t_end:
        if proc.poll() is not None:
            raise ViewerDied(_tail(proc))
        try:
            with urllib.request.urlopen(f"http://{HOST}:{port}/", timeout=1.0) as r:
                if r.status == 200:
                    return
        except OSError:
            time.sleep(0.1)
    stop(proc)
    raise ViewerDied(f"its page did not answer within {READY_S:g} s")


def _tail(proc: subprocess.Popen) -> str:
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    return f"exit code {proc.returncode}" + (f": {lines[-1][:300]}" if lines else "")


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def open_native(
    rrd: Path, settle_s: float = 3.0, blueprint: Path | None = None
) -> subprocess.Popen:
    """Start the native viewer on ``rrd`` (then the ``blueprint`` file); ViewerDied if it exits
    within ``settle_s`` (no usable display, no GPU driver), so that nobody is told a viewer
    opened that did not."""
    files = [str(rrd)] + ([] if blueprint is None else [str(blueprint)])
    proc = subprocess.Popen(
        [rerun_binary(), "--new", "--bind", HOST, *files],  # its own viewer, not another's
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
        start_new_session=True,  # the viewer is the user's window: it stays when we exit
    )
    try:
        proc.wait(settle_s)
    except subprocess.TimeoutExpired:
        if proc.stderr is not None:
            proc.stderr.close()
        return proc
    raise ViewerDied(_tail(proc))
