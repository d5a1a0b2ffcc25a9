"""A screenshot of a run in Rerun's web viewer, taken in headless Chromium (no display, no GPU).

    python -m clhbvs.report.viewer_screenshot RUN_DIR --out docs/rerun-paper.png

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
        # the pipe's ends become the child's fds 3 (commands in) and 4 (replies out)
        redirect = f'exec "$@" 3<&{to_chrome_r} 4>&{from_chrome_w}'
        self.proc = subprocess.Popen(
            ["sh", "-c", redirect, "sh", *cmd, url],
            pass_fds=(to_chrome_r, from_chrome_w),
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


def screenshot(run_dir: Path, out: Path, size=(1920, 1080), settle_s=4.0, timeout_s=180.0) -> None:
    with serve_web(run_dir / "recording.rrd") as viewer, tempfile.TemporaryDirectory() as profile:
        chrome = DevTools(viewer.url, size, profile)
        try:
            session = chrome.page_session()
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
            out.write_bytes(base64.b64decode(last or ""))
        finally:
            chrome.close()
    print(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--size", default="1920x1080", help="window size, WxH")
    a = ap.parse_args()
    if not (a.run_dir / "recording.rrd").is_file():
        sys.exit(f"error: {a.run_dir / 'recording.rrd'}: missing")
    w, h = (int(x) for x in a.size.split("x"))
    screenshot(a.run_dir, a.out, (w, h))


if __name__ == "__main__":
    main()
