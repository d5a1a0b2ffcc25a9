"""Rerun recording and the MCAP as Foxglove and Rerun read it."""

import json
import os
import re
import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml
from conftest import tiny_dict
from mcap.reader import make_reader
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.recording.rerun_view import (
    MARKS,
    PANELS,
    REFERENCE_LINES,
    SUBTASK_MARKS,
    blueprint_views,
    make_blueprint,
    series_style,
)

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures

RERUN = str(Path(sys.executable).with_name("rerun"))
runner = CliRunner()


@pytest.fixture(scope="module")
def rendered_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("rec")
    d = tiny_dict()
    d["duration_s"] = 2.0
    d["camera"].update(model="rendered", log_images_every=3)
    cfg = base / "r.yaml"
    cfg.write_text(yaml.safe_dump(d))
    res = runner.invoke(app, ["run", str(cfg), "--runs-dir", str(base), "--quiet"])
    assert res.exit_code == 0, res.output
    return base / res.output.strip().splitlines()[-1].split("/")[-1]


def entities(rrd: Path) -> set[str]:
    out = subprocess.run(
        [RERUN, "rrd", "print", str(rrd)],
        capture_output=True,
        text=True,
        check=True,
        env={"RERUN_ANALYTICS": "0"},
    ).stdout
    return set(re.findall(r" - (/\S+) - ", out)), out


def test_recording_verifies(rendered_run):
    rrd = rendered_run / "recording.rrd"
    res = subprocess.run([RERUN, "rrd", "verify", str(rrd)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_blueprint_views_point_at_logged_entities(rendered_run):
    ents, out = entities(rendered_run / "recording.rrd")
    views = blueprint_views()
    assert {k for k, _, _ in views} == {"3d", "2d", "text", "document", "series"}
    for _, name, origin in views:
        assert any(e == "/" + origin or e.startswith("/" + origin + "/") for e in ents), name
    for must in (
        "/world/camera/image",
        "/world/camera/image/frame",
        "/world/camera/image/features/outline",
        "/world/camera/image/desired/outline",
        "/world/camera_estimate",
        "/world/tag",
        "/world/robot/panda_hand",
        "/world/paths/desired",
    ):
        assert must in ents, must
    # every series the panels name is logged, with its marks, and nothing under plots/ is not
    named = {"/" + e for p in PANELS.values() for e, *_ in series_style(p)}
    marks = {f"/plots/{k}/{m}" for k in PANELS for m in (MARKS, SUBTASK_MARKS)}
    lines = {f"/plots/{k}/{leaf}" for k, leaf, *_ in REFERENCE_LINES}
    logged = {e for e in ents if e.startswith("/plots/") and e.count("/") == 3}
    assert named | marks | lines == logged
    assert any(e.startswith("/view/") for e in ents)  # the blueprint travels with the data
    assert "EncodedImage" in out and "Pinhole" in out and "Asset3D" in out
    assert "SeriesLines:names" in out and "TextLog:text" in out


def _views(container):
    for c in container.contents:
        if hasattr(c, "contents") and not hasattr(c, "origin"):
            yield from _views(c)
        else:
            yield c


def test_blueprint_shows_the_whole_run_in_every_plot():
    b = make_blueprint(37.5, 640, 480)
    series = [v for v in _views(b.root_container) if type(v).__name__ == "TimeSeriesView"]
    assert len(series) == len(PANELS)
    for v in series:
        (r,) = v.properties["TimeAxis"].view_range.as_arrow_array().to_pylist()
        assert r == {"start": 0, "end": 37_500_000_000}, v.name  # ns: 0 … duration
        ranges = v.properties["VisibleTimeRanges"].ranges.as_arrow_array().to_pylist()
        assert ranges == [{"timeline": "sim_time", "range": r}]  # the data queried: the same
    legends = {n for p in PANELS.values() for _, n, *_ in series_style(p)}
    assert "θ̃_4 (m)" in legends and "τ_7 (N·m)" in legends


def test_mcap_converts_with_rerun(rendered_run, tmp_path):
    out = tmp_path / "conv.rrd"
    cmd = [RERUN, "mcap", "convert", str(rendered_run / "log.mcap"), "-o", str(out)]
    res = subprocess.run([*cmd, "--timeline-type", "duration"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    _, text = entities(out)
    lines = text.splitlines()

    def has(entity, component):
        return any(f" - {entity} - " in ln and component in ln for ln in lines)

    assert has("/camera/image", "EncodedImage:blob")
    assert has("/tf", "Transform3D:translation")
    assert has("/camera/calibration", "Pinhole:image_from_camera")
    assert has("/clhbvs/tick", "clhbvs.Tick:message")  # a struct: inspectable, not plotted
    for key in PANELS:  # the plots come through as Rerun scalars
        assert has(f"/plots/{key}", "Scalars:scalars"), key
    verbose = subprocess.run(
        [RERUN, "rrd", "print", "-vv", str(out)], capture_output=True, text=True, check=True
    ).stdout
    assert re.search(r"message_log_time\s+┆", verbose)
    assert (
        "type: Duration(ns)" in verbose and "type: Timestamp(ns" not in verbose
    )  # from 0, not 1970


def test_mcap_plot_channels_hold_the_logged_signals(rendered_run):
    """/plots/<panel> decoded with an independent reader equals the same quantities computed
    from /clhbvs/tick and /clhbvs/ground_truth."""
    import numpy as np

    from clhbvs.recording import ros2
    from clhbvs.recording.mcap_log import PLOT_HZ, read_log

    log = read_log(rendered_run / "log.mcap")
    tk, gt = log["/clhbvs/tick"], log["/clhbvs/ground_truth"]
    got: dict[str, list] = {}
    with open(rendered_run / "log.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages(
            topics=[f"/plots/{k}" for k in PANELS]
        ):
            assert schema.name == "std_msgs/msg/Float64MultiArray" and schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr"
            got.setdefault(channel.topic, []).append(ros2.decode(message.data)[1])
    series = {c.topic: c.metadata.get("series") for c in summary.channels.values()}
    assert series["/plots/pixels"] == "u (px); v (px); u_d (px); v_d (px)"
    theta_err = tk["theta_hat"] - gt["theta"]
    expect = {
        "/plots/pixels": np.column_stack([tk["p"][:, :2], tk["p_d"][:, :2]]),
        "/plots/theta_error_1_6": theta_err[:, :6],
        "/plots/theta_error_7_11": theta_err[:, 6:],
        "/plots/torque": tk["tau"],
        "/plots/theta_rel_error": np.log10(
            np.linalg.norm(theta_err, axis=1) / np.linalg.norm(gt["theta"], axis=1)
        )[:, None],
    }
    step = round(30 / PLOT_HZ)  # every 3rd tick of the camera's 30 Hz
    for topic, want in expect.items():
        assert np.array_equal(np.array(got[topic]), want[::step]), topic


def test_ideal_runs_have_no_image_channel(tmp_path):
    d = tiny_dict()
    d["duration_s"] = 0.5
    cfg = tmp_path / "t.yaml"
    cfg.write_text(yaml.safe_dump(d))
    res = runner.invoke(app, ["run", str(cfg), "--runs-dir", str(tmp_path), "-q", "--no-rerun"])
    run = Path(res.output.strip().splitlines()[-1])
    with open(run / "log.mcap", "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert "/camera/image" not in topics and "/tf" in topics and "/plots/pixels" in topics


def test_foxglove_layout_plots_channels_of_the_log(rendered_run):
    from clhbvs.recording import topics
    from clhbvs.recording.foxglove_layout import layout
    from clhbvs.recording.panels import TABS

    shipped = json.loads(
        (Path(__file__).parent.parent / "docs" / "foxglove-layout.json").read_text()
    )
    assert shipped == layout()  # generated: python -m clhbvs.recording.foxglove_layout
    with open(rendered_run / "log.mcap", "rb") as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}

    def panels(node):
        if node.get("type") == "panel":
            return [node]
        kids = [i["content"] for i in node.get("items", [])] + [
            t["content"] for t in node.get("tabs", [])
        ]
        return [p for k in kids for p in panels(k)]

    def tabs(node):
        if node.get("type") == "tabs":
            return [t["title"] for t in node["tabs"]]
        return [t for i in node.get("items", []) for t in tabs(i["content"])]

    assert tabs(shipped["content"]) == list(TABS)
    found = panels(shipped["content"])
    assert {p["panelType"] for p in found} == {"ThreeDee", "Image", "Plot"}
    plots = [p for p in found if p["panelType"] == "Plot"]
    assert [p["title"] for p in plots] == [q.title for panel in TABS.values() for q in panel]
    assert all(p.get("title") for p in found)  # every panel titled (the current field)
    for panel in plots:
        for path in panel["config"]["paths"]:
            m = re.fullmatch(r"(/plots/\w+)\.data\[(\d+)\]", path["value"])
            assert m and m.group(1) in channels, path["value"]
            names = channels[m.group(1)].metadata["series"].split("; ")
            assert names[int(m.group(2))] == path["label"]
    for panel in found:
        config = panel["config"]
        shown = [*config.get("topics", {}), *config.get("imageMode", {}).values()]
        for topic in shown:
            assert topic in channels or topic == topics.ROBOT, topic


def test_mcap_schemas_are_foxglove_and_self_describing(rendered_run):
    with open(rendered_run / "log.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    by_topic = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert by_topic["/camera/image"].name == "foxglove.CompressedImage"
    assert by_topic["/tf"].name == "foxglove.FrameTransforms"
    assert by_topic["/camera/calibration"].name == "foxglove.CameraCalibration"
    assert by_topic["/tag/pose"].name == "foxglove.PoseInFrame"
    assert by_topic["/clhbvs/tick"].name == "clhbvs.Tick"
    for c in summary.channels.values():
        if c.topic.startswith("/plots/"):  # ROS 2 for the plots (test_mcap_plot_channels_…)
            assert c.message_encoding == "cdr" and by_topic[c.topic].encoding == "ros2msg"
            continue
        assert c.message_encoding == "protobuf" and by_topic[c.topic].encoding == "protobuf"
        assert len(by_topic[c.topic].data) > 0  # a FileDescriptorSet
    meta = {m.name for m in summary.metadata_indexes}
    assert {"config", "setup", "manifest"} <= meta


def test_manifest_metadata_matches_file(rendered_run):
    from clhbvs.recording.mcap_log import read_metadata
    from clhbvs.runner import log_manifest

    meta = json.loads(read_metadata(rendered_run / "log.mcap")["manifest"]["json"])
    on_disk = json.loads((rendered_run / "manifest.json").read_text())
    assert meta == log_manifest(on_disk) and "started_utc" not in meta
    assert "command" not in meta and "command" in on_disk
    assert "diff" not in meta["git"] and "diff" in on_disk["git"]
    assert meta["status"] == "completed" and meta["seed"] == 0


def test_no_rerun_flag_and_view_without_display(tmp_path, monkeypatch):
    cfg = tmp_path / "t.yaml"
    d = tiny_dict()
    d["duration_s"] = 0.5
    cfg.write_text(yaml.safe_dump(d))
    res = runner.invoke(app, ["run", str(cfg), "--runs-dir", str(tmp_path), "-q", "--no-rerun"])
    assert res.exit_code == 0, res.output
    run = tmp_path / res.output.strip().splitlines()[-1].split("/")[-1]
    assert (run / "log.mcap").is_file() and not (run / "recording.rrd").exists()
    res = runner.invoke(app, ["view", str(run)])
    assert res.exit_code == 2 and "recording.rrd: missing" in res.output
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    (run / "recording.rrd").write_bytes(b"")
    res = runner.invoke(app, ["view", str(run)])
    assert res.exit_code == 1 and "no display" in res.output and "--web" in res.output


def _clhbvs(*args, **kw) -> subprocess.Popen:
    exe = str(Path(sys.executable).with_name("clhbvs"))
    return subprocess.Popen([exe, *args], stdout=subprocess.PIPE, text=True, **kw)


def test_view_web_serves_the_viewer_and_the_recording_on_localhost(rendered_run):
    import signal
    import urllib.error
    import urllib.request

    from clhbvs.viewer import PortTaken, check_port, free_pair

    port = free_pair()
    proc = _clhbvs("view", str(rendered_run), "--web", "--port", str(port))
    try:
        lines = [proc.stdout.readline() for _ in range(3)]
        url = lines[1].split("open ", 1)[1].strip()
        # the viewer on the port given, the recording on the next: one fixed tunnel command
        assert url.startswith(f"http://127.0.0.1:{port}/?url=http://127.0.0.1:{port + 1}/")
        assert f"-L {port}:127.0.0.1:{port} -L {port + 1}:127.0.0.1:{port + 1}" in lines[2]
        with urllib.request.urlopen(url, timeout=10) as r:  # the viewer's page
            assert r.status == 200 and b"re_viewer" in r.read()
        from urllib.parse import parse_qs, urlsplit

        rrd_url, rbl_url = parse_qs(urlsplit(url).query)["url"]  # the recording, then the view's
        with urllib.request.urlopen(rrd_url, timeout=10) as r:  # the recording it is told of
            # fetched by the viewer's page alone: CORS for its origin, not any page's
            assert r.headers["Access-Control-Allow-Origin"] == f"http://127.0.0.1:{port}"
            assert r.read() == (rendered_run / "recording.rrd").read_bytes()
        base = rrd_url.rsplit("/", 1)[0]
        assert rbl_url == f"{base}/view.rbl"  # its blueprint (legends off the data) beside it
        with urllib.request.urlopen(rbl_url, timeout=10) as r:
            assert r.read().startswith(b"RRF")  # a Rerun file, written for this view
        assert not (rendered_run / "view.rbl").exists()  # not into the run's directory
        for name in ("", "manifest.json", "log.mcap", "../config.yaml", "%2e%2e/config.yaml"):
            with pytest.raises(urllib.error.HTTPError) as e:  # nothing else is served
                urllib.request.urlopen(f"{base}/{name}", timeout=10)
            assert e.value.code == 404, name
        rebound = urllib.request.Request(rrd_url, headers={"Host": f"evil.example:{port + 1}"})
        with pytest.raises(urllib.error.HTTPError) as e:  # a page that rebinds a name to us
            urllib.request.urlopen(rebound, timeout=10)
        assert e.value.code == 403
        with pytest.raises(PortTaken):
            check_port(port)
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 130
    check_port(port)  # the viewer went with it


def test_the_web_viewer_dies_with_a_killed_parent(rendered_run):
    import signal
    import time

    from clhbvs.viewer import PortTaken, check_port, free_pair

    port = free_pair()
    proc = _clhbvs("view", str(rendered_run), "--web", "--port", str(port))
    proc.stdout.readline()  # serving: the viewer answers
    with pytest.raises(PortTaken):
        check_port(port)
    proc.send_signal(signal.SIGKILL)  # no clean-up in the parent: the kernel's PDEATHSIG
    proc.wait()
    for _ in range(50):
        try:
            check_port(port)
            return
        except PortTaken:
            time.sleep(0.1)
    pytest.fail(f"the viewer still listens on {port} after its parent was killed")


def test_view_web_refuses_a_taken_port(rendered_run):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        res = runner.invoke(app, ["view", str(rendered_run), "--web", "--port", str(port)])
    assert res.exit_code == 2 and f"--port {port}" in res.output and "taken" in res.output


def test_robot_visuals_from_the_urdf_match_pybullet():
    """The meshes (and visual origins) read from panda.urdf are those pybullet loads."""
    import numpy as np
    import pybullet as pb
    import pybullet_data

    from clhbvs.frames import quat_xyzw_to_matrix, rpy_to_matrix
    from clhbvs.recording.robot_meshes import robot_visuals

    rng = np.random.default_rng(3)
    for rpy in rng.uniform(-3, 3, size=(20, 3)):
        q = pb.getQuaternionFromEuler(rpy.tolist())
        assert np.allclose(rpy_to_matrix(*rpy), quat_xyzw_to_matrix(q), atol=1e-12)
    c = pb.connect(pb.DIRECT)
    try:
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        body = pb.loadURDF("franka_panda/panda.urdf", useFixedBase=True, physicsClientId=c)
        shapes = pb.getVisualShapeData(body, physicsClientId=c)
        names = {j: pb.getJointInfo(body, j, physicsClientId=c)[12].decode() for j in range(11)}
        names[-1] = pb.getBodyInfo(body, physicsClientId=c)[0].decode()
    finally:
        pb.disconnect(c)
    ours = robot_visuals()
    assert [(names[s[1]], Path(s[4].decode()).resolve()) for s in shapes] == [
        (link, Path(mesh).resolve()) for link, mesh, _ in ours
    ]
    for s, (link, _, T) in zip(shapes, ours):  # pybullet's local visual frame orientation
        assert np.allclose(quat_xyzw_to_matrix(s[6]), T[:3, :3], atol=1e-6), link
    assert np.allclose(ours[-1][2][:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-9)  # π about z


@contextmanager
def _saving_server(saved: Path, with_process: bool = False):
    """A Rerun gRPC server that writes what it receives to ``saved``: the test's viewer → its
    URL (``with_process``: and its process, for a test to kill it)."""
    import socket
    import time

    from clhbvs.viewer import free_port, rerun_binary, stop

    port = free_port()
    server = subprocess.Popen(
        [rerun_binary(), "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)],
        stderr=subprocess.DEVNULL,
        env={**os.environ, "RERUN_ANALYTICS": "0"},
    )
    try:
        for _ in range(100):
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.1)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        yield (url, server) if with_process else url
    finally:
        server.send_signal(signal.SIGINT)  # it finishes its file
        server.wait(15)
        stop(server)


def _rows(rrd: Path, entity: str) -> int:
    _, text = entities(rrd)
    return sum(
        int(m)
        for m in re.findall(
            rf"with (\d+) rows .* - {re.escape(entity)} - data columns: \[Scalars", text
        )
    )


def test_live_streams_ticks_while_the_run_goes_on(tmp_path):
    """At real time, a run killed (SIGKILL: no end-of-run flush) 5 s (simulated, so ≥ 5 s of
    wall time at real time whatever the machine's load) into its 6 s has already sent its first
    ticks to the viewer, the paths so far and the mark of T_e (4 s), passed by then."""
    import time

    d = tiny_dict()
    cfg = tmp_path / "t.yaml"
    cfg.write_text(yaml.safe_dump(d))
    saved = tmp_path / "received.rrd"
    with _saving_server(saved) as url:
        proc = _clhbvs(
            "run", str(cfg), "--runs-dir", str(tmp_path), "-q", "--live-connect", url,
            "--realtime", "--progress", "plain", stderr=subprocess.PIPE,
        )  # fmt: skip
        try:
            for line in proc.stderr:  # "sim t = 1.000 s" a simulated second
                if line.startswith("sim t = 5.000"):
                    break
            else:
                raise AssertionError("the run ended before 5 s of simulation")
        finally:
            proc.kill()
            proc.wait()
        time.sleep(0.5)
    n = _rows(saved, "/plots/pixels/u")
    # ticks arrived while the run went on (an end-of-run send would give 0), and it was cut
    # before its end (how many depends on the machine's load: ≈ 150 when it is idle)
    assert 0 < n < 6 * 30, n
    ents, _ = entities(saved)
    assert {"/world/paths/actual", "/world/paths/desired"} <= ents  # not only at the end
    assert _rows(saved, "/plots/pixels/marks") >= 1  # T_e, marked as it was passed


def test_live_run_directory_is_the_one_without_live(tmp_path):
    d = tiny_dict()
    d["duration_s"] = 2.0
    cfg = tmp_path / "t.yaml"
    cfg.write_text(yaml.safe_dump(d))
    saved = tmp_path / "received.rrd"
    with _saving_server(saved) as url:
        live = runner.invoke(
            app,
            ["run", str(cfg), "--runs-dir", str(tmp_path / "live"), "-q", "--live-connect", url],
        )
    assert live.exit_code == 0, live.output
    assert _rows(saved, "/plots/pixels/u") == 61  # every tick (0 … 2 s) reached the viewer
    plain = runner.invoke(app, ["run", str(cfg), "--runs-dir", str(tmp_path / "plain"), "-q"])
    live_dir, plain_dir = (Path(r.output.strip().splitlines()[-1]) for r in (live, plain))
    assert (live_dir / "log.mcap").read_bytes() == (plain_dir / "log.mcap").read_bytes()
    m_live, m_plain = (json.loads((r / "metrics.json").read_text()) for r in (live_dir, plain_dir))
    for m in (m_live, m_plain):  # all but the wall-clock figures
        m.pop("wall_time_s"), m.pop("real_time_factor")
    assert m_live == m_plain
    assert _rows(live_dir / "recording.rrd", "/plots/pixels/u") == 61


def test_live_serves_a_web_viewer_and_refuses_bad_options(tmp_path, rendered_run):
    import socket

    d = tiny_dict()
    d["duration_s"] = 0.5
    cfg = tmp_path / "t.yaml"
    cfg.write_text(yaml.safe_dump(d))
    res = runner.invoke(
        app, ["run", str(cfg), "--live", "--live-connect", "rerun+http://x:1/proxy"]
    )
    assert res.exit_code == 2 and "one of them" in res.output
    res = runner.invoke(app, ["run", str(cfg), "--live-connect", "http://127.0.0.1:1"])
    assert res.exit_code == 2 and "rerun+http://" in res.output
    res = runner.invoke(app, ["run", str(cfg), "--live-port", "9999"])  # was ignored silently
    assert res.exit_code == 2 and "--live-port 9999" in res.output and "--live too" in res.output
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        taken = s.getsockname()[1]
        res = runner.invoke(app, ["run", str(cfg), "--live", "--live-port", str(taken)])
    assert res.exit_code == 2 and "taken" in res.output
    from clhbvs.viewer import free_pair

    port = free_pair()
    proc = _clhbvs(
        "run", str(cfg), "--runs-dir", str(tmp_path / "r"), "-q", "--live", "--live-port",
        str(port), stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        url = proc.stderr.readline().split("open ", 1)[1].strip()
        assert url.startswith(f"http://127.0.0.1:{port}/?url=rerun%2Bhttp://127.0.0.1:{port + 1}/")
        import urllib.request

        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.status == 200 and b"re_viewer" in r.read()
        assert "until Ctrl-C" in proc.stderr.readline() + proc.stderr.readline()
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0 and Path(out.strip().splitlines()[-1]).is_dir()


def test_a_run_started_with_sigint_ignored_still_stops_serving_on_sigint(tmp_path):
    """`clhbvs run --live &` in a script starts with SIGINT ignored; a supervisor's SIGINT then
    stopped the run but not the serving after it ("until Ctrl-C"). Now it ends both."""
    from clhbvs.viewer import free_pair

    d = tiny_dict()
    d["duration_s"] = 0.5
    cfg = tmp_path / "t.yaml"
    cfg.write_text(yaml.safe_dump(d))
    import signal

    ignored = lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)  # noqa: E731
    proc = _clhbvs(
        "run", str(cfg), "--runs-dir", str(tmp_path / "r"), "-q", "--live", "--live-port",
        str(free_pair()), stderr=subprocess.PIPE, preexec_fn=ignored,
    )  # fmt: skip
    for line in proc.stderr:
        if "until Ctrl-C" in line:
            break
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0 and Path(out.strip().splitlines()[-1]).is_dir()


def test_the_viewers_ports_are_fixed_by_default(monkeypatch, rendered_run):
    """view --web and run --live use 9090 and 9091 unless told (one SSH tunnel always works);
    --port N takes N and N + 1, both checked; 0 takes free ones."""
    import contextlib

    from clhbvs import viewer
    from clhbvs.viewer import PortTaken, port_pair

    asked = []

    @contextlib.contextmanager
    def fake(rrd, port=None, blueprint=None):
        asked.append(port)
        raise PortTaken("stop here")
        yield

    monkeypatch.setattr(viewer, "serve_web", fake)
    for args, want in (([], 9090), (["--port", "7000"], 7000), (["--port", "0"], None)):
        res = runner.invoke(app, ["view", str(rendered_run), "--web", *args])
        assert res.exit_code == 2 and asked[-1] == want, res.output
    port = viewer.free_pair()
    assert port_pair(port) == (port, port + 1)
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", port + 1))
        s.listen()
        with pytest.raises(PortTaken, match=str(port + 1)):
            port_pair(port)


def test_the_live_view_follows_the_newest_data_and_a_file_opens_paused():
    from clhbvs.recording.rerun_view import make_blueprint

    assert str(make_blueprint(100.0, 640, 480, live=True).time_panel.play_state) == "following"
    assert str(make_blueprint(100.0, 640, 480).time_panel.play_state) == "paused"


def test_the_results_panel_holds_the_runs_metrics_beside_the_papers(rendered_run):
    """The recording's results document is written from the run's metrics.json once they are
    computed (the recorder's process is handed them before it closes the file)."""
    from rerun.chunk import RrdReader  # rerun-sdk 0.41's reader of its own files

    from clhbvs.recording.results_doc import results_markdown

    docs = []  # (row id: the order they were logged in, text)
    for chunk in RrdReader(str(rendered_run / "recording.rrd")).store().stream().to_chunks():
        if str(chunk.entity_path) == "/results":
            batch = chunk.to_record_batch()
            rows = batch.column(batch.schema.names[0]).to_pylist()  # rerun.controls.RowId
            texts = batch.column("TextDocument:text").to_pylist()
            docs += [(bytes(r), x[0]) for r, x in zip(rows, texts)]
    metrics = json.loads((rendered_run / "metrics.json").read_text())
    text = results_markdown(metrics)
    assert "| final ‖θ̂ − θ̂_r‖/‖θ̂_r‖ | " in text and "| 4.88 % |" in text
    want = f"{100 * metrics['theta_rel_error_final']:.3g} %"
    assert f"| final ‖θ̃‖/‖θ‖ (d34 left out) | {want} |" in text
    assert text in [x for _, x in docs]  # the run's own metrics.json, as written
    assert max(docs)[1] == text  # and the newest: what the viewer shows


def test_desired_bands_share_the_colour_of_their_signal():
    from clhbvs.recording.panels import PANELS

    style = {e.rsplit("/", 1)[1]: (c, w) for e, _, c, w in series_style(PANELS["pixels"])}
    assert style["desired_u"][0][:3] == style["u"][0] and style["desired_v"][0][:3] == style["v"][0]
    assert style["desired_u"][1] > style["u"][1]  # a band under the line
    depth = {e.rsplit("/", 1)[1]: c for e, _, c, _ in series_style(PANELS["depth"])}
    assert depth["desired_z"][:3] == depth["z"]


def test_the_recording_server_follows_no_symlink(tmp_path):
    import urllib.error
    import urllib.request

    from clhbvs.viewer import serve_file

    (tmp_path / "secret.txt").write_text("not for the viewer")
    run = tmp_path / "run"
    run.mkdir()
    (run / "recording.rrd").symlink_to(tmp_path / "secret.txt")
    with serve_file(run, only={"recording.rrd"}, origin="http://127.0.0.1:1") as port:
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/recording.rrd", timeout=10)
    assert e.value.code == 404


def test_a_viewer_closed_mid_run_costs_the_stream_alone(tmp_path):
    """The viewer a run streams to dies (SIGKILL) 2 s into a 6-s run at real time: the run
    ends completed with its log, metrics and a complete recording.rrd (written by the same
    recorder process as the stream, and finished before the stream is waited for), and a
    warning names the stream."""
    d = tiny_dict()
    cfg = tmp_path / "t.yaml"
    cfg.write_text(yaml.safe_dump(d))
    with _saving_server(tmp_path / "v.rrd", with_process=True) as (url, viewer):
        proc = _clhbvs(
            "run", str(cfg), "--runs-dir", str(tmp_path / "r"), "-q", "--live-connect", url,
            "--realtime", "--progress", "plain", stderr=subprocess.PIPE,
        )  # fmt: skip
        err = []
        for line in proc.stderr:
            err.append(line)
            if line.startswith("sim t = 2.000"):
                recorders = [
                    c
                    for c in Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
                    if b"rerun_child" in Path(f"/proc/{c}/cmdline").read_bytes()
                ]
                viewer.kill()  # the viewer goes away mid-run
                break
        out, rest = proc.communicate(timeout=300)
    assert proc.returncode == 0, "".join(err) + rest
    assert len(recorders) == 1  # the file's and the stream's
    run = Path(out.strip().splitlines()[-1])
    assert json.loads((run / "manifest.json").read_text())["status"] == "completed"
    assert (run / "metrics.json").is_file()
    res = subprocess.run([RERUN, "rrd", "verify", str(run / "recording.rrd")], capture_output=True)
    assert res.returncode == 0, res.stderr
    assert _rows(run / "recording.rrd", "/plots/pixels/u") == 6 * 30 + 1  # every tick
    assert f"warning: the live stream to {url}:" in rest
    assert f"warning: {run / 'recording.rrd'}" not in rest


def test_a_live_viewer_that_died_is_not_announced_as_serving(tmp_path):
    """--live's web viewer killed during a run at real time: the run ends (exit 0) saying the
    viewer exited, instead of "serving it until Ctrl-C" with nothing there."""
    import signal as sig

    from clhbvs.viewer import free_pair

    d = tiny_dict()
    d["duration_s"] = 3.0
    cfg = tmp_path / "t.yaml"
    cfg.write_text(yaml.safe_dump(d))
    proc = _clhbvs(
        "run", str(cfg), "--runs-dir", str(tmp_path / "r"), "-q", "--no-rerun", "--live",
        "--live-port", str(free_pair()), "--realtime", stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        proc.stderr.readline()  # the URL: the viewer answers
        children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        viewers = [c for c in children if b"serve-web" in Path(f"/proc/{c}/cmdline").read_bytes()]
        assert len(viewers) == 1, children
        os.kill(int(viewers[0]), sig.SIGKILL)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "warning: the live viewer exited during the run" in err
    assert "serving it until Ctrl-C" not in err
    assert Path(out.strip().splitlines()[-1]).is_dir()


def test_the_views_legends_cover_none_of_the_runs_data(rendered_run):
    """`clhbvs view`'s blueprint (recording/legend.py, from the run's log): every panel's legend
    box, in the y range the viewer is given (or the data's own), holds none of the panel's
    points — counted here from the log's values, independently of legend_place."""
    import numpy as np

    from clhbvs.config_io import load_config
    from clhbvs.recording.legend import LINE_OF_PLOT, PAD, WIDTH_OF_PLOT, panel_legends
    from clhbvs.recording.mcap_log import read_log
    from clhbvs.recording.panels import PANELS, plot_values
    from clhbvs.recording.rerun_view import REFERENCE_LINES

    log = read_log(rendered_run / "log.mcap")
    tk, gt = log["/clhbvs/tick"], log["/clhbvs/ground_truth"]
    values = plot_values(tk, gt)
    cfg = load_config(rendered_run / "config.yaml")
    legends = panel_legends(tk["t"], values, cfg)
    assert set(legends) == set(PANELS)
    for key, panel in PANELS.items():
        ys = [values[f"plots/{key}/{leaf}"] for leaf, _ in panel.series]
        ys += [np.full(len(tk["t"]), v(cfg)) for k, _, _, v in REFERENCE_LINES if k == key]
        lines = len(ys) + 2
        h = lines * LINE_OF_PLOT + PAD
        if h >= 0.6:
            continue  # too tall to make room for: the viewer's range is kept
        corner, y_range = legends[key]
        y_all = np.concatenate(ys)
        lo, hi = y_range or (y_all.min(), y_all.max())
        right = corner.startswith("Right")
        t = tk["t"]
        in_x = (
            t >= cfg.duration_s * (1 - WIDTH_OF_PLOT)
            if right
            else t <= cfg.duration_s * WIDTH_OF_PLOT
        )
        for y in ys:
            frac = (y - lo) / max(hi - lo, 1e-12)
            in_y = frac > 1 - h if corner.endswith("Top") else frac < h
            assert not np.any(in_x & in_y & np.isfinite(y)), (key, corner, y_range)


def test_the_recording_server_serves_the_views_blueprint_beside_the_recording(
    rendered_run, tmp_path
):
    import urllib.error
    import urllib.request

    from clhbvs.report.view_blueprint import view_blueprint
    from clhbvs.viewer import serve_file

    bp = tmp_path / "view.rbl"
    view_blueprint(rendered_run).save("clhbvs", bp)
    with serve_file(rendered_run, only={"recording.rrd"}, extra={"view.rbl": bp}) as port:
        got = urllib.request.urlopen(f"http://127.0.0.1:{port}/view.rbl", timeout=10).read()
        assert got == bp.read_bytes() and len(got) > 1000
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/log.mcap", timeout=10)
    assert e.value.code == 404
