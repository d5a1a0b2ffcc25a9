"""Rerun recording and the MCAP as Foxglove and Rerun read it."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import tiny_dict
from mcap.reader import make_reader
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.recording.rerun_log import blueprint_views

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
    assert {k for k, _, _ in views} == {"3d", "2d", "series"}
    for _, name, origin in views:
        assert any(e == "/" + origin or e.startswith("/" + origin + "/") for e in ents), name
    for must in (
        "/world/camera/image",
        "/world/camera_estimate",
        "/world/tag",
        "/world/robot/panda_hand",
        "/world/paths/desired",
        "/plots/torque/tau_7",
    ):
        assert must in ents, must
    assert any(e.startswith("/view/") for e in ents)  # the blueprint travels with the data
    assert "EncodedImage" in out and "Pinhole" in out and "Asset3D" in out


def test_mcap_converts_with_rerun(rendered_run, tmp_path):
    out = tmp_path / "conv.rrd"
    res = subprocess.run(
        [RERUN, "mcap", "convert", str(rendered_run / "log.mcap"), "-o", str(out)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    _, text = entities(out)
    lines = text.splitlines()

    def has(entity, component):
        return any(f" - {entity} - " in ln and component in ln for ln in lines)

    assert has("/camera/image", "EncodedImage:blob")
    assert has("/tf", "Transform3D:translation")
    assert has("/camera/calibration", "Pinhole:image_from_camera")
    assert has("/clhbvs/tick", "clhbvs.Tick:message")
    assert has("/clhbvs/ground_truth", "clhbvs.GroundTruth:message")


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
    assert res.exit_code == 0 and "no display" in res.output


def test_robot_visuals_from_the_urdf_match_pybullet():
    """The meshes (and visual origins) read from panda.urdf are those pybullet loads."""
    import numpy as np
    import pybullet as pb
    import pybullet_data

    from clhbvs.frames import quat_xyzw_to_matrix, rpy_to_matrix
    from clhbvs.recording.rerun_log import robot_visuals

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
