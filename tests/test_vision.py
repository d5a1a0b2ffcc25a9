"""Rendered camera: image geometry, detection accuracy, sensor effects, calibration, target lost."""

import numpy as np
import pytest
import yaml
from conftest import paper_dict, tiny_dict
from typer.testing import CliRunner

from clhbvs.calibration.file import load_calibration
from clhbvs.cli import app
from clhbvs.config import ConfigError
from clhbvs.config_io import build_config
from clhbvs.frames import rotvec_to_matrix
from clhbvs.recording.mcap_log import read_events, read_images, read_log
from clhbvs.setup import build_setup
from clhbvs.vision.detect import TagDetector
from clhbvs.vision.render import Renderer, SensorModel, apply_sensor
from clhbvs.vision.tag import make_texture

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures

K = np.array([[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]])
P_TAG = np.array([[0.0, 0, 0], [0.2, 0, 0], [0.2, 0.2, 0], [0, 0.2, 0]])
TEX = make_texture(0.2)


def random_pose(rng):
    R = rotvec_to_matrix(rng.normal(scale=0.3, size=3)) @ np.diag([1.0, -1.0, -1.0])
    t = np.array([rng.uniform(-0.3, 0.2), rng.uniform(-0.2, 0.1), rng.uniform(1.35, 1.6)])
    X = P_TAG @ R.T + t
    return R, t, (X @ K.T)[:, :2] / X[:, 2:3]


def test_texture_homography_maps_marker_corners_to_projection(rng):
    """The warp is the exact planar projective map: marker corners land on the ideal pixels."""
    r = Renderer(K, 640, 480, TEX)
    A_inv = np.linalg.inv(TEX.A_plate_texel)
    for _ in range(20):
        R, t, ideal = random_pose(rng)
        H = r.image_homography(R, t)
        texel = np.c_[P_TAG[:, :2], np.ones(4)] @ A_inv.T
        uvw = texel @ H.T
        assert np.allclose(uvw[:, :2] / uvw[:, 2:3], ideal, atol=1e-9)


def test_rendered_intensities_follow_geometry(rng):
    r = Renderer(K, 640, 480, TEX, background=80)
    R, t, ideal = random_pose(rng)
    img = r.render(R, t)
    c = ideal.mean(axis=0)
    for q in ideal:  # just inside each corner: black border; beyond the plate: background
        inside = np.round(q + 0.12 * (c - q)).astype(int)
        assert img[inside[1], inside[0]] < 30
    far = np.round(c + 3.0 * (ideal[0] - c)).astype(int)
    assert img[far[1], far[0]] == 80
    assert img.shape == (480, 640) and img.dtype == np.uint8


def test_detection_accuracy_bound(rng):
    """Detected − true corners, ≈ 80 px tag: RMS ≤ 0.05 px noise-free, ≤ 0.1 px with noise."""
    r, det = Renderer(K, 640, 480, TEX), TagDetector()
    sensor = SensorModel(noise_std=4.0)
    clean, noisy = [], []
    for _ in range(40):
        R, t, ideal = random_pose(rng)
        img = r.render(R, t)
        clean.append(det.detect(img) - ideal)
        noisy.append(det.detect(apply_sensor(img, sensor, rng)) - ideal)
    assert np.sqrt(np.mean(np.square(clean))) < 0.05
    assert np.sqrt(np.mean(np.square(noisy))) < 0.1


def test_detector_reports_lost_targets(rng):
    r, det = Renderer(K, 640, 480, TEX), TagDetector()
    R, t, ideal = random_pose(rng)
    assert det.detect(r.render(R, t)) is not None
    t_out = t + np.array([1.2, 0.0, 0.0])  # mostly outside the image on the right
    assert det.detect(r.render(R, t_out)) is None
    edge_on = rotvec_to_matrix(np.array([0.0, np.deg2rad(88), 0.0])) @ R
    assert det.detect(r.render(edge_on, t)) is None


def test_sensor_effects_are_seeded():
    img = np.full((48, 64), 100, np.uint8)
    s = SensorModel(noise_std=3.0, blur_sigma_px=1.0, gain=1.2, drop_probability=0.3)
    a = [apply_sensor(img, s, np.random.default_rng(4)) for _ in range(2)]
    assert np.array_equal(a[0], a[1])
    outs = [apply_sensor(img, s, rng) for rng in [np.random.default_rng(9)] for _ in range(200)]
    dropped = sum(o is None for o in outs)
    assert 30 < dropped < 90
    kept = [o for o in outs if o is not None]
    assert abs(np.mean(kept[0]) - 120) < 2  # gain


def test_calibration_recovers_extrinsics():
    from clhbvs.setup import calibrate_lab

    res, err = calibrate_lab(build_config(paper_dict(), "paper"), 6)
    assert res.n_poses == 6
    assert err["rotation_error_deg"] < 0.2 and err["translation_error_mm"] < 2.0
    assert max(res.residuals_px) < 0.2


def test_calibrate_command_and_calibration_file(tmp_path):
    cfg_file = tmp_path / "p.yaml"
    cfg_file.write_text(yaml.safe_dump(paper_dict()))
    out = tmp_path / "cal.yaml"
    res = CliRunner().invoke(app, ["calibrate", str(cfg_file), "--poses", "5", "--out", str(out)])
    assert res.exit_code == 0, res.output
    doc = yaml.safe_load(out.read_text())
    assert doc["n_poses"] == 5 and len(doc["residuals_px"]) == 5 and "method" in doc
    D = load_calibration(out)
    d = paper_dict()
    d["calibration"]["file"] = str(out)
    S = build_setup(build_config(d, "x"))
    assert np.array_equal(S.lab.D_ref, D) and S.lab.d34 == pytest.approx(D[2, 3])
    d["calibration"]["file"] = str(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="calibration.file: .*not found"):
        build_setup(build_config(d, "x"))


def test_target_lost_hold_backoff_and_recovery(tmp_path):
    d = tiny_dict()
    d.update(duration_s=12.0)
    d["camera"].update(model="rendered", log_images_every=10)
    d["target_lost"] = {"policy": "backoff", "backoff_after_s": 0.3, "lookback_s": 1.0}
    d["trajectory"] = {
        "allow_leaving_view": True,
        "waypoints": [
            {"t_s": 0.0, "position_m": [0.35, -0.15, 0.50]},
            {"t_s": 4.0, "position_m": [0.35, -0.15, 0.50], "rotation_deg": [0, 0, 100]},
            {"t_s": 6.0, "position_m": [0.35, -0.15, 0.50], "rotation_deg": [0, 0, 100]},
            {"t_s": 10.0, "position_m": [0.35, -0.15, 0.50]},
        ],
        "reference": {"t_s": 0.0, "position_m": [0.34, -0.12, 0.52]},
    }
    cfg = tmp_path / "lv.yaml"
    cfg.write_text(yaml.safe_dump(d))
    res = CliRunner().invoke(app, ["run", str(cfg), "--runs-dir", str(tmp_path), "--quiet"])
    assert res.exit_code == 0, res.output
    run = tmp_path / res.output.strip().splitlines()[-1].split("/")[-1]
    log = read_log(run / "log.mcap")
    tick = log["/clhbvs/tick"]
    assert len(tick["t"]) == 12 * 30 + 1
    for arr in list(tick.values()) + list(log["/clhbvs/ground_truth"].values()):
        assert np.all(np.isfinite(arr))
    lost = tick["target_visible"] < 0.5
    assert 0.5 < lost.sum() / 30 < 8.0  # lost for a while
    events = read_events(run / "log.mcap")
    kinds = [e["event"] for e in events]
    assert kinds[0] == "target_lost" and kinds[-1] == "target_reacquired"
    assert kinds.count("target_lost") == kinds.count("target_reacquired")
    # while lost the estimate is frozen, and the robot is commanded to hold first
    k0 = int(np.argmax(lost[:-1] & lost[1:]))  # θ̂ is logged before each tick's update
    assert lost[k0] and np.array_equal(tick["theta_hat"][k0 + 1], tick["theta_hat"][k0])
    assert np.allclose(tick["qd_c"][k0], 0.0)
    # recovery: tracking converges again once the desired tag faces the camera
    assert not lost[-30:].any()
    assert np.linalg.norm(tick["e_v"][-1, :2]) < 1.0 and np.linalg.norm(tick["e_w"][-1]) < 0.05
    images = read_images(run / "log.mcap")
    assert len(images) == 12 * 30 // 10 + 1  # every 10th frame, seen or not
    import cv2

    frame = cv2.imdecode(np.frombuffer(images[0][1], np.uint8), cv2.IMREAD_GRAYSCALE)
    assert frame.shape == (480, 640)


def test_jpeg_compression_costs_corner_accuracy(rng):
    """A frame through JPEG (quality 80, 2 grey levels of noise): the image changes by a few
    grey levels (PSNR > 30 dB), the tag is still found and its corners move by less than
    0.1 px RMS — but more than without compression (measured: docs/rendered-camera.md)."""
    from clhbvs.vision.render import jpeg

    r = Renderer(K, 640, 480, TEX)
    errs = {0: [], 80: []}
    for _ in range(30):
        R, t, ideal = random_pose(rng)
        base = apply_sensor(r.render(R, t), SensorModel(noise_std=2.0), rng)
        for q in errs:
            img = jpeg(base, q)
            if q:
                mse = np.mean((img.astype(float) - base) ** 2)
                assert 0 < mse and 10 * np.log10(255**2 / mse) > 30
            found = TagDetector().detect(img)
            assert found is not None
            errs[q].append(found - ideal)
    rms = {q: float(np.sqrt(np.mean(np.square(e)))) for q, e in errs.items()}
    assert rms[80] < 0.1 and rms[80] > rms[0]
    assert jpeg(base, 0) is base  # 0: raw, untouched


@pytest.mark.parametrize("blur_px", [4.0, 8.0])
def test_motion_blur_is_the_exposure_average_of_a_moving_edge(blur_px):
    """The tag moves blur_px along image x during the exposure: a row across its left plate
    edge (80 → 255) becomes the ramp of the n = 9 averaged instants, slope 175·(n − 1)/(n·d)
    grey levels per px, centred on the mid-exposure edge (the image's timestamp). The detector
    finds the corners where the mid-exposure pose puts them at 4 px of blur (< 0.3 px); at 8 px
    its corners lag by ≈ 2.5 px along the motion (measured): a bias of the detector under
    blur, not of the image, whose edge stays centred."""
    from clhbvs.cameras.rendered import exposed

    r = Renderer(K, 640, 480, TEX, background=80)
    R, t = np.diag([1.0, -1.0, -1.0]), np.array([-0.1, -0.1, 1.5])
    dx = blur_px * t[2] / K[0, 0]
    shifts = np.linspace(-0.5, 0.5, 9) * dx
    img = exposed([r.render(R, t + [s, 0, 0]) for s in shifts])
    static = r.render(R, t)[200].astype(float)
    row = img[200].astype(float)

    def crossing(p):  # sub-pixel position of the mid level 167.5 on the left (rising) edge
        i = int(np.nonzero(p > 167.5)[0][0])
        return i - 1 + (167.5 - p[i - 1]) / (p[i] - p[i - 1])

    e = int(crossing(static))
    near = np.arange(e - int(blur_px) - 2, e + int(blur_px) + 3)
    ramp = near[(row[near] > 95) & (row[near] < 240)]
    slope = np.polyfit(ramp, row[ramp], 1)[0]
    assert slope == pytest.approx(175 * 8 / (9 * blur_px), rel=0.06)

    assert crossing(row) == pytest.approx(crossing(static), abs=0.25)
    X = P_TAG @ R.T + t
    found = TagDetector().detect(img)
    assert found is not None
    err = np.abs(found - (X @ K.T)[:, :2] / X[:, 2:3]).max()
    assert err < 0.3 if blur_px == 4.0 else 1.5 < err < 4.0


def test_exposure_needs_latency_and_the_rendered_model():
    d = tiny_dict()
    d["camera"].update(model="rendered", sensor={"exposure_s": 0.01}, latency_s=0.002)
    with pytest.raises(ConfigError, match="latency_s ≥ 0.005"):
        build_config(d, "x")
    d["camera"].update(model="ideal", latency_s=0.01)
    with pytest.raises(ConfigError, match="only the rendered model"):
        build_config(d, "x")


def test_procedure_calibration_is_run_once_per_lab_and_used(tmp_path, monkeypatch):
    """calibration.source: procedure — D̂_r is what `clhbvs calibrate`'s procedure finds in
    this lab (here: rendered images at 2 grey levels, 8 poses: within 0.05° and 1 mm of the
    truth), written to the cache once and read back for the next run of the same lab."""
    import clhbvs.calibration.cache as cal_mod
    from clhbvs.calibration.cache import cache_dir

    monkeypatch.setenv("CLHBVS_CACHE", str(tmp_path))
    d = tiny_dict()
    d["calibration"].update(source="procedure", poses=8)
    cfg = build_config(d, "x")
    S = build_setup(cfg)
    files = list(cache_dir().glob("*.yaml"))
    assert len(files) == 1 and np.array_equal(load_calibration(files[0]), S.lab.D_ref)
    R_err = S.lab.D_ref[:, :3] @ S.world.D[:, :3].T
    assert np.degrees(np.arccos(np.clip((np.trace(R_err) - 1) / 2, -1, 1))) < 0.05
    assert np.linalg.norm(S.lab.D_ref[:, 3] - S.world.D[:, 3]) < 1e-3
    monkeypatch.setattr(cal_mod, "calibrate", lambda *a, **k: pytest.fail("not cached"))
    assert np.array_equal(build_setup(cfg).lab.D_ref, S.lab.D_ref)  # the same lab: cached
    d["estimator"]["gamma"] = 1.0  # the estimator is not part of the lab
    assert np.array_equal(build_setup(build_config(d, "x")).lab.D_ref, S.lab.D_ref)


def test_calibrate_command_is_the_procedure_of_the_lab(tmp_path, monkeypatch):
    """`clhbvs calibrate` of a lab and the procedure calibration of the same lab (the same
    settings, the same random stream) give the same D̂_r, bit for bit."""
    monkeypatch.setenv("CLHBVS_CACHE", str(tmp_path / "cache"))
    d = tiny_dict()
    d["calibration"].update(source="procedure", poses=6, joint_noise_std_deg=0.01)
    d["robot"]["joint_offset_std_rad"] = 1e-4
    cfg_file = tmp_path / "lab.yaml"
    cfg_file.write_text(yaml.safe_dump(d))
    out = tmp_path / "cal.yaml"
    res = CliRunner().invoke(app, ["calibrate", str(cfg_file), "--out", str(out)])
    assert res.exit_code == 0, res.output
    S = build_setup(build_config(d, "x"))
    assert np.array_equal(load_calibration(out), S.lab.D_ref)


def test_the_calibration_cache_key_follows_the_code(tmp_path, monkeypatch):
    """The cache key hashes the source of every module the procedure runs: a change of one of
    them (here the solver) is a new key, a change of a module it does not run is not."""
    import shutil

    import clhbvs.calibration.cache as cache

    pkg = tmp_path / "clhbvs"
    shutil.copytree(cache.PACKAGE, pkg)
    monkeypatch.setattr(cache, "PACKAGE", pkg)
    cache.code_digest.cache_clear()
    try:
        before = cache.code_digest()
        (pkg / "report" / "table1.py").write_text("# not run by the procedure\n")
        cache.code_digest.cache_clear()
        assert cache.code_digest() == before
        solve = pkg / "calibration" / "solve.py"
        solve.write_text(solve.read_text() + "\n# a change\n")
        cache.code_digest.cache_clear()
        assert cache.code_digest() != before
    finally:
        cache.code_digest.cache_clear()
