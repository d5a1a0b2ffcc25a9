"""A screenshot of a run in Rerun's web viewer, taken in headless Chromium (no display, no GPU).

    python -m clhbvs.report.viewer_screenshot RUN_DIR --out docs/rerun-paper.png
    python -m clhbvs.report.viewer_screenshot RUN_DIR --tabs --out docs/
    python -m clhbvs.report.viewer_screenshot configs/paper.yaml --live 40 --out docs/rerun-live.png

The run's recording is served as ``clhbvs view --web`` serves it; Chromium (Debian's
``chromium``) renders the viewer with SwiftShader and is driven through the DevTools protocol
on a pipe (``--remote-debugging-pipe``: NUL-separated JSON on fds 3 and 4, so no WebSocket
library is needed). A plain ``--screenshot`` would fire before the viewer's wasm has loaded:
this waits until two screenshots a few seconds apart are the same.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from clhbvs.viewer import serve_web, stop

FLAGS = [
    "--headless=new",
    "--no-sandbox",  # root in containers and CI
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--disable-gpu-sandbox",
    "--hide-scrollbars",
    "--remote-debugging-pipe",
]


class DevTools:
    """The DevTools protocol over Chromium's pipe."""

    def __init__(self, url: str, size: tuple[int, int], profile: str):
        browser = shutil.which("chromium") or shutil.which("chromium-browser")
        if browser is None:
            sys.exit("error: chromium not found (Debian: apt-get install chromium)")
        to_chrome_r, self.to_chrome = os.pipe()
        self.from_chrome, from_chrome_w = os.pipe()

        cmd = [browser, *FLAGS, f"--window-size={size[0]},{size[1]}", f"--user-data-dir={profile}"]

        def as_3_and_4() -> None:  # the pipe's ends become the child's fds 3 (commands in)
            os.dup2(to_chrome_r, 3)  # and 4 (replies out), whatever their numbers here
            os.dup2(from_chrome_w, 4)

        self.proc = subprocess.Popen(
            [*cmd, url],
            pass_fds=(3, 4),
            preexec_fn=as_3_and_4,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self.buf, self.next_id = b"", 0

    def call(self, method: str, session: str | None = None, **params) -> dict:
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        os.write(self.to_chrome, json.dumps(msg).encode() + b"\0")
        while True:
            while b"\0" not in self.buf:
                chunk = os.read(self.from_chrome, 1 << 20)
                if not chunk:
                    raise RuntimeError("chromium closed the DevTools pipe")
                self.buf += chunk
            raw, self.buf = self.buf.split(b"\0", 1)
            reply = json.loads(raw)
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def page_session(self) -> str:
        for _ in range(100):
            pages = [
                t for t in self.call("Target.getTargets")["targetInfos"] if t["type"] == "page"
            ]
            if pages:
                res = self.call(
                    "Target.attachToTarget", targetId=pages[0]["targetId"], flatten=True
                )
                return res["sessionId"]
            time.sleep(0.1)
        raise RuntimeError("chromium opened no page")

    def close(self) -> None:
        stop(self.proc)


def _settled(chrome: DevTools, session: str, settle_s: float, timeout_s: float) -> bytes:
    """A screenshot once two taken ``settle_s`` apart are the same (the viewer has drawn)."""
    t_end, last = time.monotonic() + timeout_s, None
    time.sleep(10.0)  # the wasm viewer (≈ 30 MB) compiles under SwiftShader
    while time.monotonic() < t_end:
        png = chrome.call("Page.captureScreenshot", session, format="png")["data"]
        if png == last:
            break
        last = png
        time.sleep(settle_s)
    else:
        print(f"warning: the page kept changing for {timeout_s:g} s", file=sys.stderr)
    return base64.b64decode(last or "")


def screenshot(run_dir: Path, out: Path, size=(1920, 1080), settle_s=4.0, timeout_s=180.0) -> None:
    """The view `clhbvs view RUN_DIR --web` shows (its blueprint beside the recording)."""
    from clhbvs.report.view_blueprint import view_blueprint

    with tempfile.TemporaryDirectory() as profile:
        blueprint = Path(profile) / "view.rbl"
        view_blueprint(run_dir).save("clhbvs", blueprint)
        with serve_web(run_dir / "recording.rrd", blueprint=blueprint) as viewer:
            chrome = DevTools(viewer.url, size, profile)
            try:
                out.write_bytes(_settled(chrome, chrome.page_session(), settle_s, timeout_s))
            finally:
                chrome.close()
    print(out)


def tab_screenshots(run_dir: Path, out_dir: Path, size=(1920, 1080)) -> list[Path]:
    """A screenshot of every tab of the view: the recording with a blueprint file whose active
    tab is that one (the viewer takes the newest blueprint of the application), its legends off
    the data as `clhbvs view` places them (recording/legend.py)."""
    from clhbvs.recording.panels import TABS
    from clhbvs.report.view_blueprint import view_blueprint
    from clhbvs.viewer import serve_file

    written = []
    with tempfile.TemporaryDirectory() as tmp, serve_file(run_dir) as rrd_port:
        for i in range(len(TABS)):
            view_blueprint(run_dir, active_tab=i).save("clhbvs", Path(tmp) / f"tab{i}.rbl")
        with serve_file(Path(tmp)) as bp_port:
            for i, name in enumerate(TABS):
                rrd = f"http://127.0.0.1:{rrd_port}/recording.rrd"
                rbl = f"http://127.0.0.1:{bp_port}/tab{i}.rbl"
                profile = tempfile.mkdtemp(dir=tmp)  # a browser of its own each time
                with serve_web(run_dir / "recording.rrd") as viewer:
                    base = viewer.url.split("?", 1)[0]
                    chrome = DevTools(f"{base}?url={rrd}&url={rbl}", size, profile)
                    try:
                        png = _settled(chrome, chrome.page_session(), 4.0, 180.0)
                    finally:
                        chrome.close()
                path = out_dir / f"rerun-{name.split(',')[0].replace(' ', '-')}.png"
                path.write_bytes(png)
                written.append(path)
                print(path)
    return written


def live_screenshot(config: Path, out: Path, at_s: float, size=(1920, 1080)) -> str:
    """``clhbvs run CONFIG --live --realtime`` watched in the browser: a screenshot ``at_s``
    of wall time after the page opened, and the run's simulated time at that instant (from its
    progress lines), to read the viewer's lag against. Returns the line that says both."""
    import re
    import threading

    from clhbvs.viewer import free_pair

    port = free_pair()
    exe = str(Path(sys.executable).with_name("clhbvs"))
    cmd = [exe, "run", str(config), "--live", "--live-port", str(port), "--realtime"]
    run = subprocess.Popen(
        [*cmd, "--progress", "plain", "--no-rerun", "--runs-dir", tempfile.mkdtemp()],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    sim = {"t": 0.0}
    url, err = None, run.stderr
    assert err is not None
    try:
        for line in err:  # the URL comes first
            if "open http" in line:
                url = line.split("open ", 1)[1].strip()
                break
        if url is None:
            raise RuntimeError("the live run printed no URL")

        def follow() -> None:
            for line in err:
                m = re.match(r"sim t = ([0-9.]+) s", line)
                if m:
                    sim["t"] = float(m.group(1))

        threading.Thread(target=follow, daemon=True).start()
        with tempfile.TemporaryDirectory() as profile:
            chrome = DevTools(url, size, profile)
            try:
                session = chrome.page_session()
                time.sleep(at_s)
                t_run = sim["t"]
                png = chrome.call("Page.captureScreenshot", session, format="png")["data"]
            finally:
                chrome.close()
        out.write_bytes(base64.b64decode(png))
    finally:
        stop(run)
    line = f"{out}: taken {at_s:g} s after the page opened, the run at {t_run:.1f} s of sim time"
    print(line)
    return line


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="a run directory (or, with --live, a config)")
    ap.add_argument("--out", type=Path, required=True, help="a PNG (--tabs: a folder)")
    ap.add_argument("--size", default="1920x1080", help="window size, WxH")
    ap.add_argument("--tabs", action="store_true", help="a screenshot of every tab")
    ap.add_argument("--live", type=float, default=None, help="watch a live run: seconds to wait")
    a = ap.parse_args()
    w, h = (int(x) for x in a.size.split("x"))
    if a.live is not None:
        live_screenshot(a.run_dir, a.out, a.live, (w, h))
        return
    if not (a.run_dir / "recording.rrd").is_file():
        sys.exit(f"error: {a.run_dir / 'recording.rrd'}: missing")
    if a.tabs:
        tab_screenshots(a.run_dir, a.out, (w, h))
    else:
        screenshot(a.run_dir, a.out, (w, h))


if __name__ == "__main__":
    main()
