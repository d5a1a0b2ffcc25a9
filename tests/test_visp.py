"""The optional ViSP 3.5 backend (`make visp`): its pose, hand-eye calibration and AprilTag
detector against exact synthetic data and the renderer's truth, its conventions checked, the
calibrate command through it, and clear refusals without it.

Without clhbvs-visp these tests are skipped, unless CLHBVS_REQUIRE_VISP=1 (CI sets it after
`make visp`): then they fail, so a missing install cannot pass as a skip."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import tiny_dict
from typer.testing import CliRunner

from clhbvs.calibration.solve import Observations, solve
from clhbvs.calibration.visp_solver import solve_visp
from clhbvs.camera import project, tag_facing_camera
from clhbvs.cli import app
from clhbvs.frames import rotvec_to_matrix
from clhbvs.lab import Intrinsics
from clhbvs.vision.render import Renderer
from clhbvs.vision.tag import make_texture
from clhbvs.visp import Visp, VispMissing, available

K = np.array([[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]])
SIZE = 0.2
P_TAG = np.array([[0.0, 0, 0], [SIZE, 0, 0], [SIZE, SIZE, 0], [0, SIZE, 0]])  # Q_1..Q_4

if not available() and os.environ.get("CLHBVS_REQUIRE_VISP") == "1":
    raise RuntimeError("CLHBVS_REQUIRE_VISP=1 but clhbvs-visp is not built: run `make visp`")
needs_visp = pytest.mark.skipif(not available(), reason="the ViSP backend: make visp")
runner = CliRunner()


@pytest.fixture(scope="module")
def visp():
    with Visp() as v:
        yield v


def _T(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _random_tag_pose(rng):
    R = rotvec_to_matrix(rng.normal(scale=0.3, size=3)) @ tag_facing_camera(np.eye(3, 4))
    t = np.array([rng.uniform(-0.3, 0.2), rng.uniform(-0.2, 0.1), rng.uniform(1.35, 1.6)])
    return R, t


@needs_visp
def test_visp_is_3_5_and_its_pose_recovers_exact_projections(visp, rng):
    assert visp.version() == "3.5.0"
    for _ in range(20):
        R, t = _random_tag_pose(rng)
        pix, _ = project(K, np.hstack([R, t[:, None]]), P_TAG)
        T, residual = visp.pose(K, P_TAG, pix)
        assert np.abs(T[:3, :3] - R).max() < 1e-9 and np.abs(T[:3, 3] - t).max() < 1e-9
        assert residual < 1e-20


@needs_visp
def test_visp_hand_eye_recovers_the_camera_from_exact_transforms(visp, rng):
    """A_i = Z · B_i · X exactly (Z = T_cam_base, X = T_hand_tag): ViSP's eye-in-hand solution
    with rMe_i = B_i⁻¹ and cMo_i = A_i is eMc = Z⁻¹ (clhbvs/calibration/visp_solver.py)."""
    Z = _T(rotvec_to_matrix(rng.normal(size=3)), rng.normal(size=3))
    X = _T(rotvec_to_matrix(rng.normal(scale=0.5, size=3)), rng.normal(scale=0.1, size=3))
    B = [_T(rotvec_to_matrix(rng.normal(size=3)), rng.normal(scale=0.3, size=3)) for _ in range(8)]
    eMc = visp.hand_eye([Z @ b @ X for b in B], [np.linalg.inv(b) for b in B])
    assert np.abs(eMc - np.linalg.inv(Z)).max() < 1e-8


@needs_visp
def test_visp_calibration_of_exact_observations_is_the_true_camera(rng):
    """solve_visp on corners projected exactly through a known camera: D̂_r is that
    camera, the tag's mount is found, the corners reproject to 0 — as ours does on the same."""
    D = np.hstack([rotvec_to_matrix([2.9, 0.1, -0.2]), [[0.1], [0.3], [1.5]]])
    T_hand_tag = _T(rotvec_to_matrix([0.1, -0.2, 0.05]), [0.01, 0.02, 0.1])
    obs = Observations()
    for _ in range(10):
        R_b, t_b = rotvec_to_matrix(rng.normal(scale=0.3, size=3)), rng.normal(scale=0.1, size=3)
        R_bt, p_bt = R_b @ T_hand_tag[:3, :3], R_b @ T_hand_tag[:3, 3] + t_b
        pix, _ = project(K, D, p_bt + P_TAG @ R_bt.T)
        R_ct = D[:, :3] @ R_bt
        obs.A_R.append(R_ct), obs.A_t.append(D[:, :3] @ p_bt + D[:, 3])
        obs.B_R.append(R_b), obs.B_t.append(t_b), obs.pixels.append(pix)
        obs.q_read.append(np.zeros(7))
    intr = Intrinsics(K, (0.0,) * 5)
    theirs, ours = solve_visp(intr, P_TAG, obs), solve(intr, P_TAG, obs, "shah")
    for r in (theirs, ours):
        assert np.abs(r.D - D).max() < 1e-7 and np.abs(r.T_hand_tag - T_hand_tag).max() < 1e-7
        assert max(r.residuals_px) < 1e-5
    assert theirs.method == "visp-3.5.0-vpPose+vpHandEyeCalibration"


@needs_visp
def test_visp_apriltag_corners_order_and_pixel_origin_against_the_renderer(visp, rng):
    """On 40 noise-free rendered frames: ViSP's raw corners 0..3 are Q_3, Q_4, Q_1, Q_2 and sit
    +0.5 px from ours in u and v (its pixel centres at +½, ours at integers); with both taken
    off (VispTagDetector) they are within 0.07 px RMS of the truth."""
    from clhbvs.visp.detect import ORIGIN_PX, TO_Q, VispTagDetector

    rend = Renderer(K, 640, 480, make_texture(SIZE))
    det = VispTagDetector(visp, SIZE, K)
    raw, fixed = [], []
    for _ in range(40):
        R, t = _random_tag_pose(rng)
        true, _ = project(K, np.hstack([R, t[:, None]]), P_TAG)
        img = rend.render(R, t)
        [(tag_id, corners, _)] = visp.apriltag(img, SIZE, K)
        assert tag_id == 0
        raw.append(corners[TO_Q] - true)
        fixed.append(det.detect(img) - true)
    assert np.allclose(np.mean(raw, axis=(0, 1)), [ORIGIN_PX] * 2, atol=0.01)
    assert np.sqrt(np.mean(np.square(fixed))) < 0.07  # 0.059 here; ours 0.01 (test_vision)


@needs_visp
def test_visp_apriltag_pose_gives_the_tags_centre_depth(visp, rng):
    """ViSP's pose of the tag (its centred frame) against the truth on noise-free frames: the
    centre's depth within 2 mm at 1.35–1.6 m."""
    from clhbvs.visp.detect import VispTagDetector

    rend, det = Renderer(K, 640, 480, make_texture(SIZE)), VispTagDetector(visp, SIZE, K)
    errs = []
    for _ in range(20):
        R, t = _random_tag_pose(rng)
        _, T = det.find(rend.render(R, t), SIZE, K)
        errs.append(T[2, 3] - (R @ P_TAG.mean(axis=0) + t)[2])
    assert np.max(np.abs(errs)) < 2e-3


@needs_visp
def test_calibrate_with_the_visp_solver_on_the_procedures_images(tmp_path):
    """`clhbvs calibrate --solver visp`: the same poses and images as ours, solved by ViSP;
    the file names ViSP; with the tiny lab's small effects both are within 1 mm of the truth
    and 2 mm of each other."""
    cfg_file = tmp_path / "lab.yaml"
    d = tiny_dict()
    d["calibration"].update(poses=8, joint_noise_std_deg=0.01)
    cfg_file.write_text(yaml.safe_dump(d))
    docs = {}
    for solver in ("visp", "clhbvs"):
        out = tmp_path / f"{solver}.yaml"
        res = runner.invoke(
            app, ["calibrate", str(cfg_file), "--solver", solver, "--out", str(out)]
        )
        assert res.exit_code == 0, res.output
        docs[solver] = yaml.safe_load(out.read_text())
    assert docs["visp"]["method"].startswith("visp-3.5.0-")
    assert docs["clhbvs"]["method"].startswith("opencv-")
    assert docs["visp"]["n_poses"] == docs["clhbvs"]["n_poses"] == 8
    a, b = (np.array(docs[s]["D_ref"]) for s in ("visp", "clhbvs"))
    for doc in docs.values():  # 0.15 mm (ViSP), 0.50 mm (ours) here
        assert doc["simulation_check"]["translation_error_mm"] < 1.0
    assert 0 < np.abs(a - b).max() < 2e-3  # 0.9e-3 here


def test_without_the_helper_visp_asks_exit_2_saying_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setenv("CLHBVS_VISP", str(tmp_path / "no-such-helper"))
    assert not available()
    with pytest.raises(VispMissing, match="make visp"):
        Visp()
    cfg_file = tmp_path / "c.yaml"
    cfg_file.write_text(yaml.safe_dump(tiny_dict()))
    res = runner.invoke(app, ["calibrate", str(cfg_file), "--solver", "visp", "--out",
                              str(tmp_path / "c.yaml.out")])  # fmt: skip
    assert res.exit_code == 2 and "calibration.method: visp" in res.output
    assert "make visp" in res.output and not (tmp_path / "c.yaml.out").exists()
    res = runner.invoke(app, ["calibrate", str(cfg_file), "--solver", "visp", "--method", "li"])
    assert res.exit_code == 2 and "--method" in res.output
    rendered = ["--set", "camera.model=rendered", "--set", "camera.detector=visp"]
    runs = ["--runs-dir", str(tmp_path / "runs")]
    res = runner.invoke(app, ["run", str(cfg_file), *runs, *rendered])
    assert res.exit_code == 2 and "camera.detector: visp" in res.output
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())
    res = runner.invoke(app, ["results", "--list"])  # make results leaves ViSP's sweep out
    assert res.exit_code == 0 and "configs/sweeps/detectors.yaml" not in res.stdout
    assert "skipped configs/sweeps/detectors.yaml" in res.output


def _run(tmp_path, d, *sets):
    cfg_file = tmp_path / f"{d['name']}.yaml"
    cfg_file.write_text(yaml.safe_dump(d))
    args = ["run", str(cfg_file), "--runs-dir", str(tmp_path / "runs"), "-q", "--no-rerun"]
    res = runner.invoke(app, args + [a for s in sets for a in ("--set", s)])
    assert res.exit_code == 0, res.output
    return Path(res.output.strip().splitlines()[-1])


@needs_visp
def test_a_rendered_run_with_the_visp_detector_measures_its_corner_error(tmp_path):
    """camera.detector: visp in a closed-loop run: the corners the controller got are ViSP's,
    0.03–0.1 px from the truth (metrics' p − p_true), where ours are ≈ 0.012 px."""
    d = tiny_dict()
    d.update(name="det", duration_s=3.0)
    noise = {}
    for det in ("visp", "clhbvs"):
        run = _run(tmp_path, d, "camera.model=rendered", f"camera.detector={det}")
        noise[det] = json.loads((run / "metrics.json").read_text())["pixel_noise_std_measured"]
    assert 0.03 < noise["visp"] < 0.1 and noise["clhbvs"] < 0.02, noise


@needs_visp
def test_compare_visp_adds_the_calibrated_baseline_on_visps_calibration(tmp_path):
    """compare --visp on a procedure-calibrated run: a fourth row, "calibrated (ViSP 3.5)",
    whose D̂_r is ViSP's calibration of the lab (a cache entry of its own), the others'
    the run's."""
    d = tiny_dict()
    d.update(name="cv", duration_s=2.0)
    d["calibration"].update(source="procedure", poses=6)
    run = _run(tmp_path, d)
    res = runner.invoke(app, ["compare", str(run), "--visp", "--out", str(tmp_path / "cmp")])
    assert res.exit_code == 0, res.output
    md = (tmp_path / "cmp" / "compare.md").read_text()
    assert "calibrated (ViSP 3.5)" in md and "calibrated (ViSP-style)" in md
    pins = {}
    for other in (tmp_path / "runs").iterdir():
        cfg = yaml.safe_load((other / "config.yaml").read_text())
        pins[(cfg["estimator"]["kind"], cfg["calibration"]["method"])] = json.loads(
            (other / "manifest.json").read_text()
        )["calibration_cache"]["sha256"]
    assert len(pins) == 4 and pins[("fixed", "visp")] != pins[("fixed", "shah")]
    assert pins[("fixed", "shah")] == pins[("composite", "shah")] == pins[("gradient", "shah")]


def test_compare_visp_refuses_a_run_without_a_procedure_calibration(tmp_path):
    d = tiny_dict()
    d.update(name="pert", duration_s=1.0)
    run = _run(tmp_path, d)
    res = runner.invoke(app, ["compare", str(run), "--visp"])
    assert res.exit_code == 2 and "calibration.source: procedure" in res.output
