"""Foxglove live: a client of the WebSocket server that `clhbvs run --foxglove` starts receives
every channel of the run's log, announced with the log's own schema, while the run goes on; and
`clhbvs view --foxglove` serves a finished run the same way."""

import base64
import json
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
import websockets.sync.client as websockets
import yaml
from conftest import tiny_dict
from mcap.reader import make_reader
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.recording.foxglove_live import ROBOT_TOPIC

pytestmark = pytest.mark.system


def _start(*args: str) -> subprocess.Popen:
    exe = str(Path(sys.executable).with_name("clhbvs"))
    return subprocess.Popen([exe, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _url(proc: subprocess.Popen) -> str:
    for _ in range(20):
        line = proc.stderr.readline()
        if "foxglove: open ws://" in line:
            return line.split("open ", 1)[1].split()[0]
    raise AssertionError("no foxglove URL printed")


def _listen(url: str, until, timeout_s: float = 180.0) -> tuple[dict, dict]:
    """(topic → the advertised channel, topic → messages received), subscribing to every
    channel as it is announced, until ``until(channels, counts)``."""
    channels, counts, by_sub = {}, {}, {}
    deadline = time.monotonic() + timeout_s
    with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=30) as ws:
        while time.monotonic() < deadline and not until(channels, counts):
            try:
                m = ws.recv(timeout=1.0)
            except TimeoutError:
                continue
            if isinstance(m, str):
                msg = json.loads(m)
                if msg["op"] == "advertise":
                    subs = []
                    for ch in msg["channels"]:
                        channels[ch["topic"]], by_sub[ch["id"]] = ch, ch["topic"]
                        subs.append({"id": ch["id"], "channelId": ch["id"]})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif m[0] == 1:  # message data: sub id (u32), log time (u64), payload
                (sub,) = struct.unpack_from("<I", m, 1)
                counts[by_sub[sub]] = counts.get(by_sub[sub], 0) + 1
    return channels, counts


def _log_channels(log: Path) -> dict:
    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    return {
        c.topic: (c.message_encoding, summary.schemas[c.schema_id], dict(c.metadata))
        for c in summary.channels.values()
    }


def _check_schemas(channels: dict, log: Path) -> None:
    for topic, (encoding, schema, metadata) in _log_channels(log).items():
        ch = channels[topic]
        assert (ch["encoding"], ch["schemaName"]) == (encoding, schema.name), topic
        text = schema.encoding in ("ros2msg", "jsonschema")  # binary schemas travel in base64
        sent = ch["schema"].encode() if text else base64.b64decode(ch["schema"])
        assert sent == schema.data and ch.get("metadata", {}) == metadata, topic


def _stop(proc: subprocess.Popen) -> int:
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise


def test_a_live_run_serves_every_channel_of_its_log_with_its_schema(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(tiny_dict()))
    runs = tmp_path / "runs"
    args = ["run", str(cfg), "--runs-dir", str(runs), "-q", "--no-rerun", "--realtime"]
    proc = _start(*args, "--foxglove", "--foxglove-port", "0")
    try:
        url = _url(proc)
        # the run lasts 6 s at real time; every topic of the log repeats but the latched ones
        channels, counts = _listen(
            url,
            lambda ch, n: len(n) >= 13 and ROBOT_TOPIC in n and n.get("/clhbvs/tick", 0) >= 150,
        )
        # its directory is printed when the run has ended (it then serves until Ctrl-C): on a
        # loaded machine the ticks above arrive before the run's last second is simulated
        run_line = proc.stdout.readline()
    finally:
        code = _stop(proc)
    assert code in (0, 130)
    (run_dir,) = runs.iterdir()
    assert run_line.strip() == str(run_dir)
    log = run_dir / "log.mcap"
    with_messages = {c.topic for _, c, _ in make_reader(open(log, "rb")).iter_messages()}
    assert set(channels) == set(_log_channels(log)) | {ROBOT_TOPIC}
    _check_schemas(channels, log)
    assert with_messages | {ROBOT_TOPIC} <= set(counts), with_messages - set(counts)
    assert {t for t in counts if t.startswith("/plots/")} == {
        t for t in with_messages if t.startswith("/plots/")
    }  # the plots stream as the run goes on, not only at its end
    assert "series" in channels["/plots/pixels"]["metadata"]  # the series' names travel
    assert json.loads((run_dir / "manifest.json").read_text())["status"] == "completed"


def test_view_foxglove_replays_a_finished_run(tmp_path):
    cfg = tmp_path / "tiny.yaml"
    d = tiny_dict()
    d["duration_s"] = 2.0
    cfg.write_text(yaml.safe_dump(d))
    res = CliRunner().invoke(app, ["run", str(cfg), "--runs-dir", str(tmp_path), "-q"])
    assert res.exit_code == 0, res.output
    run_dir = Path(res.output.strip().splitlines()[-1])
    proc = _start("view", str(run_dir), "--foxglove", "--port", "0", "--speed", "0.5")
    try:
        url = _url(proc)
        channels, counts = _listen(
            url, lambda ch, n: n.get("/clhbvs/tick", 0) >= 61 and ROBOT_TOPIC in n
        )
    finally:
        _stop(proc)
    _check_schemas(channels, run_dir / "log.mcap")
    assert counts["/clhbvs/tick"] == 61 and counts[ROBOT_TOPIC] >= 1


def test_foxglove_options_are_checked_before_the_run(tmp_path):
    import socket

    cfg = tmp_path / "t.yaml"
    d = tiny_dict()
    d["duration_s"] = 0.5
    cfg.write_text(yaml.safe_dump(d))
    res = CliRunner().invoke(app, ["run", str(cfg), "--foxglove-port", "9"])
    assert res.exit_code == 2 and "give --foxglove too" in res.output
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        taken = s.getsockname()[1]
        res = CliRunner().invoke(
            app,
            ["run", str(cfg), "--runs-dir", str(tmp_path / "r"), "--foxglove", "--foxglove-port",
             str(taken)],
        )  # fmt: skip
    assert res.exit_code == 2 and f"127.0.0.1:{taken}" in res.output and "in use" in res.output
    assert not (tmp_path / "r").exists()
