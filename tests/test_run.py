"""Short closed-loop runs through the CLI: run directory, log, metrics, determinism."""

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import ROOT, tiny_dict
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.metrics import theta_rel_error
from clhbvs.recording.mcap_log import read_log, read_metadata
from clhbvs.recording.schema import TICK_FIELDS, TRUTH_FIELDS

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures

runner = CliRunner()


def run_cli(config, runs, *sets):
    args = ["run", str(config), "--runs-dir", str(runs), "--quiet"]
    for s in sets:
        args += ["--set", s]
    return runner.invoke(app, args)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("tiny")
    cfg = base / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(tiny_dict()))
    res = run_cli(cfg, base / "runs")
    assert res.exit_code == 0, res.output
    return cfg, base, res


def test_run_directory_contents(tiny_run):
    cfg, base, res = tiny_run
    run_dir = base / "runs" / res.output.strip().splitlines()[-1].split("/")[-1]
    assert run_dir.is_dir() and run_dir.name.startswith("tiny-")
    for name in ("config.yaml", "manifest.json", "log.mcap", "metrics.json"):
        assert (run_dir / name).is_file(), name
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["status"] == "completed" and manifest["seed"] == 0
    assert manifest["packages"]["pybullet"] and "commit" in manifest["git"]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    for key in (
        "status",
        "sim_duration_s",
        "wall_time_s",
        "theta_true",
        "theta_hat_final",
        "theta_rel_error_final",
        "d34_true",
        "d34_used",
        "theta_convergence_time_s",
        "pixel_error_rms_steady",
        "pixel_error_max_steady",
        "rotation_error_mean_steady",
        "depth_tracking_error_max_steady_m",
        "depth_estimation_error_max_steady_m",
        "psi_min_eig_frozen",
        "table1",
    ):
        assert key in metrics, key
    assert metrics["sim_duration_s"] == pytest.approx(6.0)


def test_log_is_complete_and_decodable(tiny_run):
    _, base, res = tiny_run
    run_dir = base / "runs" / res.output.strip().splitlines()[-1].split("/")[-1]
    log = read_log(run_dir / "log.mcap")
    tick, gt = log["/clhbvs/tick"], log["/clhbvs/ground_truth"]
    assert len(tick["t"]) == 6 * 30 + 1 == len(gt["t"])
    assert np.allclose(np.diff(tick["t"]), 1 / 30)
    assert set(tick) == set(TICK_FIELDS) and set(gt) == set(TRUTH_FIELDS)
    for arr in list(tick.values()) + list(gt.values()):
        assert np.all(np.isfinite(arr))
    meta = read_metadata(run_dir / "log.mcap")
    assert "yaml" in meta["config"] and float(meta["setup"]["d34_used"]) > 0
    # the simulator's ground truth agrees with the controller's view when noise-free
    assert np.allclose(tick["p"], gt["p_true"])
    # learning in 6 s (T_e = 4 s; measured: ‖θ̃‖/‖θ‖ 0.67 → 0.0194, |ẑ − z| 1.3 mm, pixel
    # error 0.006 px at the end; the long-run limits are in test_loop.py)
    rel = theta_rel_error(tick["theta_hat"], gt["theta"])
    assert rel[0] > 0.5 and rel[-1] < 0.025
    assert abs(tick["z_hat"][-1] - gt["z"][-1]) < 0.005
    assert np.linalg.norm(tick["e_v"][-1, :2]) < 0.05
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["theta_rel_error_final"] == rel[-1]  # the log's last tick


def test_same_seed_same_bytes_other_seed_other_noise(tmp_path):
    cfg = tmp_path / "n.yaml"
    d = tiny_dict()
    d["duration_s"] = 1.0
    d["camera"]["pixel_noise_std_px"] = 0.3
    cfg.write_text(yaml.safe_dump(d))
    dirs = []
    for seed in (5, 5, 6):
        res = run_cli(cfg, tmp_path / "runs", f"seed={seed}")
        assert res.exit_code == 0, res.output
        dirs.append(tmp_path / "runs" / res.output.strip().splitlines()[-1].split("/")[-1])
    assert len(set(dirs)) == 3
    logs = [(d / "log.mcap").read_bytes() for d in dirs]
    assert logs[0] == logs[1]
    assert logs[0] != logs[2]
    p = [read_log(d / "log.mcap")["/clhbvs/tick"]["p"] for d in dirs]
    assert not np.allclose(p[0], p[2])


def test_cli_bad_field_exits_2_and_writes_nothing(tiny_config_file, tmp_path):
    runs = tmp_path / "runs"
    res = run_cli(tiny_config_file, runs, "estimator.kapa=1")
    assert res.exit_code == 2
    assert "estimator.kapa: unknown field" in res.output
    res = run_cli(tiny_config_file, runs, "estimator.theta0=[1, 2]")
    assert res.exit_code == 2 and "estimator.theta0" in res.output
    res = run_cli(tmp_path / "missing.yaml", runs)
    assert res.exit_code == 2 and "config file not found" in res.output
    assert not runs.exists() or not any(runs.iterdir())


def test_validate_and_metrics_commands(tiny_config_file, tiny_run, tmp_path):
    res = runner.invoke(app, ["validate", str(tiny_config_file)])
    assert res.exit_code == 0 and "ok" in res.output
    res = runner.invoke(app, ["validate", str(tiny_config_file), "--set", "duration_s=-1"])
    assert res.exit_code == 2 and "duration_s" in res.output
    res = runner.invoke(app, ["metrics", str(tmp_path)])
    assert res.exit_code == 2 and "not a run directory" in res.output


@pytest.mark.parametrize(
    "args", [["--help"], ["validate", "configs/paper.yaml"], ["config", "schema"]]
)
def test_commands_that_do_not_simulate_load_no_simulator(args):
    """`clhbvs --help`, `validate` and `config schema` load neither pybullet nor OpenCV, SciPy,
    matplotlib or Rerun (they start in a fraction of a second)."""
    code = (
        "import sys\nfrom clhbvs.cli import app\nsys.argv = ['clhbvs', *sys.argv[1:]]\n"
        "try:\n    app()\nexcept SystemExit:\n    pass\n"
        "heavy = ('pybullet', 'cv2', 'scipy', 'matplotlib', 'rerun')\n"
        "print('LOADED', sorted(m for m in sys.modules if m.split('.')[0] in heavy))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=ROOT, timeout=120
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "LOADED []", res.stdout[-500:]


def test_metrics_json_is_valid_json_even_when_a_metric_is_undefined(tmp_path):
    """A run of one tick has no bound (NaN inside numpy): metrics.json says null, never NaN,
    which JSON does not have (a strict reader refuses it)."""
    import json

    from conftest import paper_dict

    from clhbvs.config_io import build_config
    from clhbvs.rundir import atomic_write_json
    from clhbvs.runner import run_to_dir
    from clhbvs.setup import build_setup

    def strict(text: str):
        return json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))

    atomic_write_json(tmp_path / "x.json", {"a": float("nan"), "b": [float("inf"), 1.5]})
    assert strict((tmp_path / "x.json").read_text()) == {"a": None, "b": [None, 1.5]}
    d = paper_dict()
    d["duration_s"] = 1.0 / 30.0
    cfg = build_config(d, "one-tick")
    run_dir, m = run_to_dir(cfg, build_setup(cfg), tmp_path, rerun=False)
    got = strict((run_dir / "metrics.json").read_text(encoding="utf-8"))
    assert got["n_ticks"] <= 2 and got["theta_crlb_rel"] is None


@pytest.mark.parametrize("ticks", [2, 3, 4])
def test_a_run_too_short_for_a_bound_has_metrics_without_one(tmp_path, ticks):
    """A run stopped in its first ticks (Ctrl-C at start-up) has a singular information: no
    LinAlgError, metrics.json with every bound and every error over a bound null (an error
    over an infinite bound is not an efficiency of 0)."""
    import json

    from conftest import paper_dict

    from clhbvs.config_io import build_config
    from clhbvs.runner import run_to_dir
    from clhbvs.setup import build_setup

    d = paper_dict()
    d["duration_s"] = (ticks - 1) / 30.0
    cfg = build_config(d, "short")
    run_dir, m = run_to_dir(cfg, build_setup(cfg), tmp_path, rerun=False)
    got = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
    assert got["n_ticks"] == ticks and got["status"] == "completed"
    assert got["theta_crlb_rel"] is None and got["theta_error_over_bound"] is None
