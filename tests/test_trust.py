"""Trustworthy runs: bad input, damaged logs, faults, signals, SIGKILL recovery, determinism."""

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import PAPER, tiny_dict
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.config import ConfigError
from clhbvs.config_io import load_config
from clhbvs.measurement import DegenerateMeasurement, HomographyMeasurer
from clhbvs.recording.mcap_log import read_events, read_log
from clhbvs.rundir import atomic_write_json, create_run_dir

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures

runner = CliRunner()
CLHBVS = str(Path(sys.executable).with_name("clhbvs"))
K = np.array([[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]])


def write_cfg(tmp_path, d, name="c.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(d))
    return p


# ---- bad input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "line, replacement, needle",
    [
        ("seed: 0", "seed: 0755", "octal"),
        ("duration_s: 100.0", "duration_s: 1:40", "base-60"),  # YAML 1.1: 100 in base 60
        ("duration_s: 100.0", "duration_s: 1_00.0", "only in YAML 1.1"),  # digit separators
        ("seed: 0", "seed: 0b101", "only in YAML 1.1"),  # YAML 1.1: 5
        ("seed: 0", "seed: 1_000", "only in YAML 1.1"),
        ("  fps: 30.0", "  fps: 0", "camera.fps"),
        ("physics_hz: 990.0", "physics_hz: -990", "physics_hz"),
        ("name: paper", "name: on", "name"),  # YAML 1.1: a boolean
        ("  rho: 3.0", "  rho: .nan", "estimator.rho"),
        ("  kappa: 15.0", "  kappa: .inf", "estimator.kappa"),
        ("  d34: reference", "  d34: true", "estimator.d34"),
    ],
)
def test_yaml_traps_name_the_field(tmp_path, line, replacement, needle):
    lines = PAPER.read_text().splitlines()
    hits = [i for i, ln in enumerate(lines) if ln.split("#")[0].rstrip() == line]
    assert len(hits) == 1, line
    lines[hits[0]] = replacement
    p = tmp_path / "c.yaml"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert needle in str(exc.value)
    res = runner.invoke(app, ["run", str(p), "--runs-dir", str(tmp_path / "runs"), "-q"])
    assert res.exit_code == 2 and needle in res.output and "Traceback" not in res.output
    assert not (tmp_path / "runs").exists()


def test_unreachable_trajectory_is_refused_before_running(tmp_path):
    d = tiny_dict()
    d["trajectory"]["waypoints"][1]["position_m"] = [0.95, -0.1, 0.5]
    d["trajectory"]["allow_leaving_view"] = True
    res = runner.invoke(
        app, ["run", str(write_cfg(tmp_path, d)), "--runs-dir", str(tmp_path / "runs"), "-q"]
    )
    assert res.exit_code == 2 and "out of the Panda's reach" in res.output
    assert not (tmp_path / "runs").exists()


def test_config_schema_and_validate(tmp_path):
    res = runner.invoke(app, ["config", "schema"])
    assert res.exit_code == 0
    schema = json.loads(res.output)
    assert "estimator" in schema["properties"] and schema["additionalProperties"] is False
    res = runner.invoke(app, ["validate", str(PAPER), "--set", "camera.look_at_m=[0, 2, 0.7]"])
    assert res.exit_code == 2 and "error:" in res.output


# ---- damaged logs ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def run20(tmp_path_factory):
    base = tmp_path_factory.mktemp("r20")
    d = tiny_dict()
    d["duration_s"] = 10.0
    res = runner.invoke(
        app, ["run", str(write_cfg(base, d)), "--runs-dir", str(base), "-q", "--no-rerun"]
    )
    assert res.exit_code == 0, res.output
    return base / res.output.strip().splitlines()[-1].split("/")[-1]


def _damage(run: Path, damage: str) -> None:
    """Cut the log at a fraction of its ticks' data (not the summary, nor the /plots/* written
    at close after them), or flip a byte in the middle of it."""
    from mcap.reader import make_reader

    data = bytearray((run / "log.mcap").read_bytes())
    with open(run / "log.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    (tick_id,) = (c.id for c in summary.channels.values() if c.topic == "/clhbvs/tick")
    chunks = [c for c in summary.chunk_indexes if tick_id in c.message_index_offsets]
    data_end = max(c.chunk_start_offset + c.chunk_length for c in chunks)
    if damage == "flip":
        data[data_end // 2] ^= 0xFF
    else:
        data = data[: int(data_end * int(damage[3:]) / 100)]
    (run / "log.mcap").write_bytes(bytes(data))


@pytest.mark.parametrize("damage", ["cut30", "cut50", "cut90", "flip"])
def test_a_damaged_log_is_read_through_a_salvaged_copy(run20, tmp_path, damage):
    """load_run (what plot, metrics and compare read a run with) recovers every intact chunk
    into log.salvaged.mcap and says so; a cut keeps a prefix of the ticks, exactly."""
    from clhbvs.report.rundata import load_run

    run = tmp_path / "run"
    shutil.copytree(run20, run)
    _damage(run, damage)
    loaded = load_run(run)
    assert any("damaged — recovered" in note for note in loaded.notes)
    tick = read_log(run / "log.salvaged.mcap")["/clhbvs/tick"]
    ref = read_log(run20 / "log.mcap")["/clhbvs/tick"]
    n = len(tick["t"])
    assert 0 < n < len(ref["t"]) and len(loaded.t) == n
    if damage != "flip":  # a cut keeps a prefix, exactly
        assert np.array_equal(tick["theta_hat"], ref["theta_hat"][:n])
        frac = int(damage[3:]) / 100
        assert n >= frac * len(ref["t"]) - 2 * 30  # at most ≈ 1 s more than the cut is lost


@pytest.mark.system
def test_plot_salvages_a_damaged_log(run20, tmp_path):
    """End to end: `clhbvs plot` of a cut log warns, draws every figure, exits 0."""
    run = tmp_path / "run"
    shutil.copytree(run20, run)
    _damage(run, "cut50")
    res = runner.invoke(app, ["plot", str(run), "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert "damaged — recovered" in res.output
    assert (run / "figures" / "fig4.png").is_file()


def test_plot_on_garbage_fails_clearly(run20, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(run20, run)
    (run / "log.mcap").write_bytes(os.urandom(5000))
    res = runner.invoke(app, ["plot", str(run)])
    assert res.exit_code == 2 and "log.mcap" in res.output and "Traceback" not in res.output


# ---- faults ---------------------------------------------------------------------------------


def test_degenerate_homography_is_refused():
    p_ref = np.array([[189, 241], [268, 241], [266, 163], [185, 163]], float)
    m = HomographyMeasurer(K, p_ref)
    m.n_r = np.array([0.0, 0.0, 1.0])
    collinear = np.array([[100, 100], [150, 101], [200, 102], [250, 103]], float)
    with pytest.raises(DegenerateMeasurement, match="collinear"):
        m.measure(collinear)


def test_divergence_guard_stops_the_run(tmp_path):
    d = tiny_dict(gamma=5.0e4, kappa=15.0)
    res = runner.invoke(
        app, ["run", str(write_cfg(tmp_path, d)), "--runs-dir", str(tmp_path), "-q", "--no-rerun"]
    )
    assert res.exit_code == 1 and "diverged" in res.output
    run = tmp_path / res.output.strip().splitlines()[0].split("/")[-1]
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["status"] == "failed" and "divergence guard" in metrics["reason"]
    assert any(e["event"] == "estimate_diverged" for e in read_events(run / "log.mcap"))
    log = read_log(run / "log.mcap")
    for arr in list(log["/clhbvs/tick"].values()) + list(log["/clhbvs/ground_truth"].values()):
        assert np.all(np.isfinite(arr))


def test_joint_limits_are_respected():
    import pybullet as pb

    from clhbvs.robot import Panda, tag_mount

    c = pb.connect(pb.DIRECT)
    try:
        r = Panda(c, 1 / 990, tag_mount(0.2, [0.07, 0, 0.06])[0])
        q = (r.q_lower + r.q_upper) / 2
        q[3] = r.q_upper[3] - 0.01  # inside the margin
        qd = r.limit_command(np.r_[q, 0, 0], np.full(7, 10.0))
        assert qd[3] <= 0.0  # may not push further out
        assert np.all(np.abs(qd) <= r.qd_max + 1e-12)  # velocity limits
        assert "joint 4" in r.at_limit(np.r_[q, 0, 0])
    finally:
        pb.disconnect(c)


# ---- signals and crashes --------------------------------------------------------------------


def start_run(tmp_path, duration=60.0):
    d = tiny_dict()
    d["duration_s"] = duration
    cfg = write_cfg(tmp_path, d)
    return subprocess.Popen(
        [CLHBVS, "run", str(cfg), "--runs-dir", str(tmp_path / "runs"), "--progress", "plain"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for_sim_time(proc, t_min):
    last = None
    while True:
        line = proc.stderr.readline()
        if not line:
            raise AssertionError("the run ended early")
        if line.startswith("sim t = "):
            last = float(line.split()[3])
            if last >= t_min:
                return last


def test_sigterm_finishes_the_run_cleanly(tmp_path):
    proc = start_run(tmp_path)
    wait_for_sim_time(proc, 3.0)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    run = Path(out.strip().splitlines()[-1])
    manifest = json.loads((run / "manifest.json").read_text())
    metrics = json.loads((run / "metrics.json").read_text())
    assert manifest["status"] == metrics["status"] == "interrupted"
    assert "SIGTERM" in manifest["reason"]
    assert 3.0 <= metrics["sim_duration_s"] < 60.0
    log = read_log(run / "log.mcap")  # complete and indexed: no salvage needed
    assert len(log["/clhbvs/tick"]["t"]) == metrics["n_ticks"]
    rerun = str(Path(sys.executable).with_name("rerun"))
    assert (
        subprocess.run(
            [rerun, "rrd", "verify", str(run / "recording.rrd")], capture_output=True
        ).returncode
        == 0
    )


def test_sigkill_loses_at_most_about_a_second(tmp_path):
    proc = start_run(tmp_path)
    t_seen = wait_for_sim_time(proc, 4.0)
    proc.kill()
    proc.wait(timeout=30)
    runs = list((tmp_path / "runs").iterdir())
    assert len(runs) == 1
    run = runs[0]
    assert json.loads((run / "manifest.json").read_text())["status"] == "running"
    res = runner.invoke(app, ["salvage", str(run)])
    assert res.exit_code == 0, res.output
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["status"] == "killed"
    tick = read_log(run / "log.mcap")["/clhbvs/tick"]
    recovered = tick["t"][-1]
    assert recovered >= t_seen - 1.0 - 1e-9  # flushed every simulated second
    assert len(tick["t"]) == int(round(recovered * 30)) + 1  # no gap inside
    assert (run / "log.damaged.mcap").is_file() and (run / "metrics.json").is_file()
    assert manifest["salvage"]["messages"] > 0


# ---- reproducibility ------------------------------------------------------------------------


def test_parallel_runs_are_byte_identical(tmp_path):
    d = tiny_dict()
    d["duration_s"] = 3.0
    d["camera"]["pixel_noise_std_px"] = 0.4
    cfg = write_cfg(tmp_path, d)
    procs = [
        subprocess.Popen(
            [
                CLHBVS,
                "run",
                str(cfg),
                "--runs-dir",
                str(tmp_path / "runs"),
                "-q",
                "--set",
                "seed=11",
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    dirs = [Path(p.communicate(timeout=120)[0].strip().splitlines()[-1]) for p in procs]
    assert all(p.returncode == 0 for p in procs) and dirs[0] != dirs[1]
    assert (dirs[0] / "log.mcap").read_bytes() == (dirs[1] / "log.mcap").read_bytes()
    m = [json.loads((x / "metrics.json").read_text()) for x in dirs]
    for k in ("wall_time_s", "real_time_factor"):
        m[0].pop(k), m[1].pop(k)
    assert m[0] == m[1]


def test_run_dirs_are_unique_and_writes_atomic(tmp_path):
    a, b = create_run_dir(tmp_path, "x"), create_run_dir(tmp_path, "x")
    assert a != b and a.is_dir() and b.is_dir()
    atomic_write_json(a / "m.json", {"k": 1})
    assert json.loads((a / "m.json").read_text()) == {"k": 1}
    assert [p.name for p in a.iterdir()] == ["m.json"]  # no temp file left behind


def test_no_pybullet_banner_and_stderr_still_works():
    """pybullet's load-time banner is kept off stderr; later stderr output still gets through."""
    code = (
        "import sys; import clhbvs.robot; from clhbvs._pybullet import pb; "
        "print('after', file=sys.stderr); pb.connect(pb.DIRECT)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "pybullet build time" not in res.stderr + res.stdout
    assert "after" in res.stderr
    res = subprocess.run([CLHBVS, "validate", str(PAPER)], capture_output=True, text=True)
    assert res.returncode == 0 and "pybullet build time" not in res.stderr + res.stdout
    assert ": ok (" in res.stdout


# ---- issue 16, round 2 --------------------------------------------------------------------


def _calibration_file(path, D):
    path.write_text(yaml.safe_dump({"D_ref": np.asarray(D).tolist()}))
    return path


@pytest.mark.parametrize(
    "defect, message",
    [
        ("zeros", "not a rotation"),
        ("negative_d34", "d34 = -1.5"),
        ("sheared", "not a rotation"),
        ("reflection", "reflection"),
        ("behind", "behind the camera"),
    ],
)
def test_calibration_files_are_validated(tmp_path, defect, message):
    """16.2: a calibration file that is not a camera pose is refused, naming the problem."""
    from conftest import tiny_dict

    from clhbvs.config_io import build_config
    from clhbvs.setup import build_setup

    d = tiny_dict()
    S = build_setup(build_config(d, "x"))
    D = S.world.D.copy()
    if defect == "zeros":
        D = np.zeros((3, 4))
    elif defect == "negative_d34":
        D[2, 3] = -1.5
    elif defect == "sheared":
        D[:, :3] = D[:, :3] @ np.array([[1, 0.1, 0], [0, 1, 0], [0, 0, 1.0]])
    elif defect == "reflection":
        D[:, :3] = -D[:, :3]
        D[:, 3] = -D[:, 3]
        D[2, 3] = abs(D[2, 3])
    elif defect == "behind":  # a proper pose, d34 > 0, but the tag's plane behind the camera
        D[2, 3] = 0.2
    d["calibration"]["file"] = str(_calibration_file(tmp_path / "c.yaml", D))
    with pytest.raises(ConfigError, match=message):
        build_setup(build_config(d, "x"))


def test_a_relative_calibration_file_means_the_file_the_run_used(tmp_path, monkeypatch):
    """16.1: a run made with a relative calibration.file in folder A; compare from folder B,
    which holds another file of that name, builds the baselines from A's file (same d34); a
    changed file is refused, not silently used."""
    from conftest import tiny_dict

    from clhbvs.config_io import build_config
    from clhbvs.report.rundata import load_run
    from clhbvs.setup import build_setup

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    D = build_setup(build_config(tiny_dict(), "x")).world.D.copy()
    D[2, 3] += 0.01
    _calibration_file(a / "cal.yaml", D)
    other = D.copy()
    other[2, 3] = 1.5
    _calibration_file(b / "cal.yaml", other)
    d = tiny_dict()
    d["duration_s"] = 1.0
    d["calibration"]["file"] = "cal.yaml"
    (a / "cfg.yaml").write_text(yaml.safe_dump(d))
    monkeypatch.chdir(a)
    res = runner.invoke(app, ["run", "cfg.yaml", "--runs-dir", str(tmp_path / "runs"), "-q"])
    assert res.exit_code == 0, res.output
    run = Path(res.output.strip().splitlines()[-1])
    cfg = yaml.safe_load((run / "config.yaml").read_text())["calibration"]
    assert cfg["file"] == str(a / "cal.yaml") and len(cfg["file_sha256"]) == 64
    monkeypatch.chdir(b)
    res = runner.invoke(app, ["compare", str(run)])
    assert res.exit_code == 0, res.output
    for r in load_run(run).path.parent.iterdir():
        if r != run and (r / "log.mcap").is_file():
            D_used = np.array(json.loads(load_run(r).setup["D_ref"]))
            assert np.allclose(D_used, D)  # A's file, not B's
    _calibration_file(a / "cal.yaml", other)  # the file changes after the run
    for r in run.parent.iterdir():  # no baseline to reuse: they must be made again
        if r != run:
            shutil.rmtree(r)
    res = runner.invoke(app, ["compare", str(run), "--out", str(tmp_path / "c2")])
    assert res.exit_code == 2 and "not the file this config was made with" in res.output


@pytest.mark.parametrize("text", ["duration_s=1:30", "seed=1:00:00", "duration_s=1:30.5"])
def test_base_60_numbers_are_refused(tiny_config_file, text):
    """16.9: YAML 1.1 reads 1:30 as 90 (base 60); a config never means that."""
    with pytest.raises(ConfigError, match="base-60"):
        load_config(tiny_config_file, [text])


@pytest.mark.parametrize(
    "change, message",
    [
        ({"grid": {"seed": []}}, "grid.seed: a non-empty list"),
        ({"grid": {"seed": 3}}, "grid.seed: a non-empty list"),
        ({"set": "duration_s=2"}, "set: a list of dotted.path=value"),
        ({"name": ".."}, "name: '..'"),
        ({"name": "a/b"}, "name: 'a/b'"),
    ],
)
def test_bad_sweep_files_are_refused(tmp_path, change, message):
    """16.9: an empty or scalar grid, `set:` as a string, a name that leaves runs/sweeps."""
    from clhbvs.sweep import load_sweep

    spec = {"base": str(PAPER), "name": "s", "grid": {"seed": [0]}, **change}
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(spec))
    with pytest.raises(ConfigError, match=message):
        load_sweep(p)


def test_a_sweep_without_a_name_or_in_another_sweeps_directory_is_refused(tmp_path, monkeypatch):
    """25.21: a sweep file named `...yaml` without `name:` wrote into runs/ itself (its stem,
    `..`, under runs/sweeps/); `--out` an existing sweep's directory overwrote its sweep.json.
    Both exit 2 naming the problem, nothing written."""
    monkeypatch.chdir(tmp_path)
    spec = {"base": str(PAPER), "set": ["duration_s=0.5"], "grid": {"seed": [0]}}
    p = tmp_path / "...yaml"
    p.write_text(yaml.safe_dump(spec))
    res = runner.invoke(app, ["sweep", str(p), "--no-plots"])
    assert res.exit_code == 2 and "give the sweep a name:" in res.output, res.output
    assert "'..'" in res.output and not (tmp_path / "runs").exists()
    other = tmp_path / "o"
    other.mkdir()
    held = {"sweep_file": "a.yaml", "spec": {"name": "a"}, "jobs": []}
    (other / "sweep.json").write_text(json.dumps(held))
    b = tmp_path / "b.yaml"
    b.write_text(yaml.safe_dump({**spec, "name": "b"}))
    res = runner.invoke(app, ["sweep", str(b), "--out", str(other), "--no-plots"])
    assert res.exit_code == 2 and "holds the sweep 'a'" in res.output, res.output
    assert json.loads((other / "sweep.json").read_text()) == held
    assert sorted(x.name for x in other.iterdir()) == ["sweep.json"]


def test_sweep_prints_its_job_count_and_caps_workers(tmp_path):
    """16.6: the job count comes first; more workers than jobs start no idle processes."""
    spec = {
        "base": str(PAPER),
        "name": "one",
        "set": ["duration_s=0.5", "estimator.t_e_s=0.3", "estimator.tau_d_s=0.3"],
        "grid": {"seed": [0]},
    }
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(spec))
    res = runner.invoke(
        app, ["sweep", str(p), "-j", "8", "--out", str(tmp_path / "o"), "--no-plots"]
    )
    assert res.exit_code == 0, res.output
    assert "1 jobs, 1 to run on 1 worker(s)" in res.output


@pytest.mark.parametrize("content", [b"\x00\x01\xffbinary", "name: caf\xe9\n".encode("latin-1")])
def test_config_files_that_are_not_utf8_text_exit_2(tmp_path, content):
    """16.8: a binary or Latin-1 config: exit 2 naming the file, not a traceback."""
    p = tmp_path / "c.yaml"
    p.write_bytes(content)
    res = runner.invoke(app, ["validate", str(p)])
    assert res.exit_code == 2 and "not UTF-8 text" in res.output and str(p) in res.output


def test_the_shipped_configs_load_in_a_c_locale(tmp_path):
    """16.8: a pure-ASCII locale (C, UTF-8 mode off) reads configs/paper.yaml (its comments
    are UTF-8)."""
    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0", "PYTHONIOENCODING": ""}
    res = subprocess.run(
        [sys.executable, "-m", "clhbvs.cli", "validate", str(PAPER)],
        capture_output=True,
        env=env,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr.decode("utf-8", "replace")


def test_runs_dir_that_is_a_file_exits_2(tiny_config_file, tmp_path):
    """16.8: --runs-dir naming a file: exit 2 naming it, nothing else written."""
    f = tmp_path / "afile"
    f.write_text("x")
    res = runner.invoke(app, ["run", str(tiny_config_file), "--runs-dir", str(f), "-q"])
    assert res.exit_code == 2 and "--runs-dir" in res.output and "is a file" in res.output
    assert f.read_text() == "x"


@pytest.fixture(scope="module")
def run1(tmp_path_factory):
    """A 1-s tiny run (its directory)."""
    from conftest import tiny_dict

    base = tmp_path_factory.mktemp("r1")
    d = tiny_dict()
    d["duration_s"] = 1.0
    res = runner.invoke(
        app, ["run", str(write_cfg(base, d)), "--runs-dir", str(base / "r"), "-q", "--no-rerun"]
    )
    assert res.exit_code == 0, res.output
    return Path(res.output.strip().splitlines()[-1])


@pytest.mark.parametrize("metrics", ["{not json", "[1, 2, 3]", ""])
def test_a_damaged_metrics_json_is_a_note_and_metrics_come_from_the_log(run1, tmp_path, metrics):
    """16.8: a corrupt or list-valued metrics.json: load_run notes it and the metrics are
    recomputed from the log (what plot reports with)."""
    from clhbvs.report.rundata import load_run

    run = tmp_path / "run"
    shutil.copytree(run1, run)
    good = json.loads((run / "metrics.json").read_text())
    (run / "metrics.json").write_text(metrics)
    loaded = load_run(run)
    assert any("metrics recomputed from the log" in n for n in loaded.notes)
    again = loaded.computed_metrics()
    assert again["theta_rel_error_final"] == good["theta_rel_error_final"]


@pytest.mark.system
def test_plot_with_a_damaged_metrics_json_warns_and_plots(run1, tmp_path):
    """End to end: a warning, the figures from the log, exit 0."""
    run = tmp_path / "run"
    shutil.copytree(run1, run)
    (run / "metrics.json").write_text("{not json")
    res = runner.invoke(app, ["plot", str(run)])
    assert res.exit_code == 0, res.output
    assert "warning:" in res.output and "metrics recomputed from the log" in res.output
    assert (run / "figures" / "table1.md").is_file()


def test_absurd_theta0_is_refused_and_a_numerical_failure_ends_the_run(tmp_path, monkeypatch):
    """16.8: θ0 = 1e308 crashed mid-run with a traceback and no metrics. Now |θ0_i| ≤ 1e3 is
    checked (exit 2, field named); a numerical failure inside the loop still ends the run as
    failed, with an event, the reason and its metrics."""
    from conftest import tiny_dict

    import clhbvs.agent as servo

    bad = tiny_dict()
    bad["estimator"]["theta0"] = [1.0e308] + [1.0] * 10
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump(bad))
    res = runner.invoke(app, ["validate", str(cfg)])
    assert res.exit_code == 2 and "estimator.theta0.0" in res.output

    calls = {"n": 0}
    real = servo.hbvs_law

    def failing(*a, **k):
        calls["n"] += 1
        if calls["n"] > 20:
            raise np.linalg.LinAlgError("Eigenvalues did not converge")
        return real(*a, **k)

    monkeypatch.setattr(servo, "hbvs_law", failing)
    d = tiny_dict()
    d["duration_s"] = 2.0
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(d))
    res = runner.invoke(app, ["run", str(good), "--runs-dir", str(tmp_path / "r"), "-q"])
    assert res.exit_code == 1 and "numerical failure" in res.output
    run = next((tmp_path / "r").iterdir())
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["status"] == "failed" and "LinAlgError" in metrics["reason"]
    assert metrics["n_ticks"] == 20
    assert read_events(run / "log.mcap")[-1]["event"] == "estimate_diverged"


def test_the_log_depends_on_the_experiment_not_the_command_line(tmp_path, monkeypatch):
    """16.10: another --runs-dir, an absolute instead of a relative config path, duration 1
    written as 1.0: the same experiment, the same log.mcap bytes (manifest.json keeps the
    command)."""
    from conftest import tiny_dict

    d = tiny_dict()
    d["duration_s"] = 1
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(d))
    monkeypatch.chdir(tmp_path)
    logs = []
    for cfg, runs, sets in (
        ("t.yaml", "runs-a", []),
        (str(tmp_path / "t.yaml"), str(tmp_path / "runs-b"), ["--set", "duration_s=1.0"]),
    ):
        res = runner.invoke(app, ["run", cfg, "--runs-dir", runs, "-q", "--no-rerun", *sets])
        assert res.exit_code == 0, res.output
        run = Path(res.output.strip().splitlines()[-1])
        logs.append((run / "log.mcap").read_bytes())
        assert json.loads((run / "manifest.json").read_text())["config_file"] == cfg
    assert logs[0] == logs[1]


def test_calibrate_out_must_be_a_file_path(tiny_config_file, tmp_path):
    """16.8: `calibrate --out` naming a directory (or a missing folder): exit 2, no temp file."""
    res = runner.invoke(app, ["calibrate", str(tiny_config_file), "--out", str(tmp_path)])
    assert res.exit_code == 2 and "is a directory" in res.output
    assert not [f for f in tmp_path.iterdir() if f.name.startswith(".")]
    res = runner.invoke(
        app, ["calibrate", str(tiny_config_file), "--out", str(tmp_path / "no/c.yaml")]
    )
    assert res.exit_code == 2 and "does not exist" in res.output


# ---- issue 16 item 3: signals reach the workers, no orphans, one sweep per directory ---------


def _children(pid: int) -> list[int]:
    """Live children of pid, from /proc (no ps needed)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] not in ("Z", "X"):
            out.append(int(stat.parent.name))
    return sorted(out)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = (
        Path(f"/proc/{pid}/stat").read_text().split()[2] if Path(f"/proc/{pid}").exists() else "X"
    )
    return state not in ("Z", "X")  # a zombie has exited


def _start_sweep(tmp_path, n=4, duration=30.0):
    d = tiny_dict()
    d["duration_s"] = duration
    d["trajectory"]["waypoints"][-1]["t_s"] = duration
    base = write_cfg(tmp_path, d, "base.yaml")
    spec = {"base": str(base), "name": "sig", "grid": {"seed": list(range(n))}}
    sweep = write_cfg(tmp_path, spec, "sweep.yaml")
    out = tmp_path / "out"
    cmd = [CLHBVS, "sweep", str(sweep), "--out", str(out), "--workers", "2", "--no-plots"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    for line in proc.stderr:  # the workers exist once the job count is printed
        if "to run on" in line:
            break
    workers = []
    for _ in range(100):
        workers = [
            p for p in _children(proc.pid) if "spawn_main" in Path(f"/proc/{p}/cmdline").read_text()
        ]
        if len(workers) == 2:
            break
        subprocess.run(["sleep", "0.1"])
    assert len(workers) == 2
    return proc, workers, cmd, out


def _wait_gone(pids, timeout=10.0):
    import time

    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout and any(_alive(p) for p in pids):
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def test_sigterm_to_a_sweep_stops_its_workers_and_exits_130(tmp_path):
    """ae52dcc: the parent died, its 2 workers simulated on and then blocked forever."""
    proc, workers, _, out = _start_sweep(tmp_path)
    try:
        subprocess.run(["sleep", "1"])
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 130
        assert "interrupted" in proc.stderr.read()
        assert _wait_gone(workers) == []
    finally:
        proc.kill()
        for pid in workers:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_sigkill_to_a_sweep_leaves_no_worker(tmp_path):
    proc, workers, _, _ = _start_sweep(tmp_path)
    proc.kill()
    proc.wait(timeout=10)
    assert _wait_gone(workers, timeout=5) == []  # they notice within POLL_S


def test_a_spawned_worker_whose_parent_dies_during_its_imports_ends_then(tmp_path):
    """A sweep worker is spawned: it imports the main module (clhbvs.cli, then the rest, ≈ 1 s,
    more on a loaded machine) before the pool's initializer runs. Killed in that window, its
    parent left it to finish them first (1.7–2.6 s seen). Here the main module imports
    clhbvs.cli and then takes 60 s more; the parent exits at once: the worker is gone long
    before (it watches its parent from clhbvs.cli's import on)."""
    import time

    main = tmp_path / "slow_main.py"  # the parent exits before the worker runs a line
    main.write_text(
        "import time\n"
        "import clhbvs.cli\n"
        "if __name__ != '__main__':\n"
        "    time.sleep(60)  # the rest of a slow start-up\n"
        "def work():\n"
        "    pass\n"
        "if __name__ == '__main__':\n"
        "    import multiprocessing as mp, os\n"
        "    from clhbvs.children import spawning_workers\n"
        "    with spawning_workers():  # as the sweep's pool starts its workers\n"
        "        p = mp.get_context('spawn').Process(target=work)\n"
        "        p.start()\n"
        "    print(p.pid, flush=True)\n"
        "    os._exit(0)\n"
    )
    parent = subprocess.Popen([sys.executable, str(main)], stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())  # (the child holds the pipe: no communicate)
    assert parent.wait(timeout=60) == 0
    t0 = time.monotonic()
    assert _wait_gone([child], timeout=30) == [], "the worker outlived its parent"
    assert time.monotonic() - t0 < 30


def test_a_second_sweep_on_the_same_directory_is_refused(tmp_path):
    proc, workers, cmd, out = _start_sweep(tmp_path)
    try:
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        assert second.returncode == 2
        assert "another `clhbvs sweep` is running" in second.stderr
        assert f"pid {proc.pid}" in second.stderr
    finally:
        proc.kill()
        proc.wait(timeout=10)
    _wait_gone(workers)


def _cli_run(config: Path, runs: Path) -> Path:
    """A run made by the command line, as a user makes it; its directory."""
    cmd = [CLHBVS, "run", str(config), "--runs-dir", str(runs), "-q", "--no-rerun"]
    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return Path(res.stdout.strip().splitlines()[-1])


def test_sigterm_to_plot_takes_its_workers_along(tmp_path, tiny_config_file):
    """ae52dcc: `clhbvs plot` died on SIGTERM and left its 2 figure workers hung."""
    run_dir = str(_cli_run(tiny_config_file, tmp_path))
    proc = subprocess.Popen([CLHBVS, "plot", run_dir], stderr=subprocess.PIPE, text=True)
    workers = []
    try:
        for _ in range(300):  # the figure workers are forked once the log is loaded
            workers = _children(proc.pid)
            if len(workers) >= 2 or proc.poll() is not None:
                break
            subprocess.run(["sleep", "0.02"])
        assert len(workers) >= 2, "plot ended before its workers could be seen"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 130
        assert _wait_gone(workers) == []
    finally:  # a failure must not leave the processes behind
        for pid in [proc.pid, *workers]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


# ---- issue 16 items 5, 6, 8: bounded work from small inputs, no tracebacks ------------------


@pytest.mark.parametrize(
    "override, needle",
    [
        ("physics_hz=9.9e+8", "physics steps per camera frame"),  # 33 M steps a tick
        ("duration_s=1.0e+12", "control ticks, more than"),  # 14.6 TiB of reference
        ("camera.width_px=200000", "camera.width_px"),
        ("camera.K=[[1.0e-300, 0, 320], [0, 1.0e-300, 240], [0, 0, 1]]", "focal lengths"),
    ],
)
def test_unbounded_work_is_refused_at_validation(override, needle):
    res = runner.invoke(app, ["validate", str(PAPER), "--set", override])
    assert res.exit_code == 2 and needle in res.output


def test_a_tag_too_small_to_be_read_is_refused_at_validation():
    """A 1e-9-m tag crashed validation (LinAlgError in the reference homography); a 1-mm one
    passed. A tag must span 8 px in the reference image (8 cells a side, a pixel a cell)."""
    for size, px in (("1e-9", "4.1e-07 px"), ("0.001", "0.41 px")):
        res = runner.invoke(app, ["validate", str(PAPER), "--set", f"robot.tag.size_m={size}"])
        assert res.exit_code == 2, res.output
        assert "robot.tag.size_m" in res.output and px in res.output
    res = runner.invoke(app, ["validate", str(PAPER), "--set", "robot.tag.size_m=0.02"])
    assert res.exit_code == 0, res.output  # 8.2 px across: readable


def _bomb(levels: int = 12) -> str:
    text = "a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]\n"
    for i in range(1, levels):
        text += f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]\n"
    return text


@pytest.mark.parametrize(
    "text, needle",
    [
        (_bomb(), "expands to more than"),  # 9^12 values from 1 kB
        ("a: " + "[" * 50_000 + "]" * 50_000 + "\n", "nested too deeply"),
        ("a: " + "[" * 100 + "]" * 100 + "\n", "nested more than"),
        ("? [1, 2]\n: 3\n", "a list cannot be a key"),
        ("? {a: 1}\n: 3\n", "a dict cannot be a key"),
        ("# padding\n" * 120_000, "more than the 1 MiB"),
    ],
)
def test_yaml_that_would_not_end_or_crash_exits_2(tmp_path, text, needle):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    res = subprocess.run([CLHBVS, "validate", str(p)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stderr
    assert needle in res.stderr and str(p) in res.stderr and "Traceback" not in res.stderr


@pytest.mark.parametrize(
    "random, needle",
    [
        ({"n": "many"}, "random.n: a whole number"),
        (
            {"n": 2, "draws": {"seed": {"kind": "integer", "lo": 0, "high": 5}}},
            "takes ['high', 'low']",
        ),
        ({"n": 2, "draws": {"seed": {"kind": "choice", "values": []}}}, "a non-empty list"),
        ({"n": 2, "draws": {"seed": 5}}, "a mapping with kind"),
    ],
)
def test_bad_random_draws_are_refused(tmp_path, random, needle):
    sweep = write_cfg(tmp_path, {"base": str(PAPER), "random": random}, "s.yaml")
    res = runner.invoke(app, ["sweep", str(sweep), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and needle in res.output


def test_huge_sweeps_are_refused_or_need_yes(tmp_path):
    grid = {f"controller.Kp.{i % 3}": [1e-5, 2e-5, 3e-5, 4e-5] for i in range(3)}
    grid.update({"estimator.kappa": [1.0, 2.0, 3.0, 4.0], "estimator.gamma": [0.1, 0.2, 0.3, 0.4]})
    big = write_cfg(tmp_path, {"base": str(PAPER), "grid": grid, "random": {"n": 50}}, "big.yaml")
    res = runner.invoke(app, ["sweep", str(big), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "51200 jobs" in res.output and "pass --yes" in res.output
    huge = {f"estimator.theta0.{i}": [0.1, 0.2, 0.3, 0.4] for i in range(10)}  # 4^10 jobs
    p = write_cfg(tmp_path, {"base": str(PAPER), "grid": huge}, "huge.yaml")
    res = runner.invoke(app, ["sweep", str(p), "--out", str(tmp_path / "o2")])
    assert res.exit_code == 2 and "more than 100,000" in res.output
    assert not (tmp_path / "o").exists() and not (tmp_path / "o2").exists()


# ---- issue 16 item 4 and the random-signal test: every ending leaves a complete directory -----


def _finished(run_dir: Path) -> float | None:
    """The time (s since the epoch) the run's manifest says it finished; None: not yet."""
    from datetime import datetime

    try:
        manifest = json.loads((run_dir / "manifest.json").read_text())
    except (OSError, ValueError):
        return None
    stamp = manifest.get("finished_utc")
    return None if stamp is None else datetime.fromisoformat(stamp).timestamp()


def test_sigterm_at_random_instants_of_a_run_leaves_complete_directories(tmp_path):
    """SIGTERM at 8 seeded instants across the whole life of `clhbvs run` (start-up, set-up,
    the loop, the metrics, after the last tick): exit 130 whenever the signal arrived before
    the process ended; each run directory left behind is complete — manifest interrupted or
    completed, a readable log, metrics.json — and none is made once a stop was asked for first."""
    import time

    d = tiny_dict()
    cfg = write_cfg(tmp_path, d)
    base = [CLHBVS, "run", str(cfg), "-q", "--no-rerun"]
    t0 = time.monotonic()
    subprocess.run([*base, "--runs-dir", str(tmp_path / "ref")], check=True, capture_output=True)
    life = time.monotonic() - t0
    rng = np.random.default_rng(16)
    for k, at in enumerate(rng.uniform(0.0, 1.1 * life, 8)):
        runs = tmp_path / f"r{k}"
        proc = subprocess.Popen([*base, "--runs-dir", str(runs)], stderr=subprocess.PIPE, text=True)
        time.sleep(at)
        ended_first = proc.poll() is not None
        sent = time.time()
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=60)
        err = proc.stderr.read()
        assert "Traceback" not in err, err
        made = list(runs.glob("*/")) if runs.exists() else []
        # whether the run had ended (its manifest's finished_utc) when the signal was sent:
        # the run's own clock, not a guess from the reference run's length (a busy machine)
        ended = [_finished(d) for d in made]
        after_end = bool(made) and all(e is not None and sent >= e for e in ended)
        # 130, or killed by the signal where Python runs no handler: while it starts (before
        # clhbvs is imported, nothing made) or while it shuts down (the run ended);
        # exit 0 only if the signal came as the process was already exiting
        ok = code == 130 or (code == -signal.SIGTERM and (not made or after_end))
        ok = ok or (code == 0 and (ended_first or after_end) and len(made) == 1)
        assert ok, (at, life, code, err, ended, sent)
        for run_dir in made:
            manifest = json.loads((run_dir / "manifest.json").read_text())
            assert manifest["status"] in ("completed", "interrupted"), (at, manifest["status"])
            metrics = json.loads((run_dir / "metrics.json").read_text())
            assert metrics["status"] == manifest["status"]
            assert len(read_log(run_dir / "log.mcap")["/clhbvs/tick"]["t"]) == metrics["n_ticks"]


def test_stdout_on_a_full_device_is_an_error_line_not_a_traceback(tmp_path, tiny_config_file):
    """ae52dcc: a completed run with stdout on /dev/full exited 1 with a traceback."""
    runs = tmp_path / "runs"
    with open("/dev/full", "w") as full:
        res = subprocess.run(
            [CLHBVS, "run", str(tiny_config_file), "--runs-dir", str(runs), "-q", "--no-rerun"],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
        )
    assert res.returncode == 1
    assert "error: cannot write to standard output" in res.stderr and "Traceback" not in res.stderr
    (run_dir,) = runs.iterdir()  # the run itself is complete
    assert json.loads((run_dir / "metrics.json").read_text())["status"] == "completed"


def test_metrics_names_a_bad_manifest_and_reads_a_half_log_like_plot(tmp_path, tiny_config_file):
    """ae52dcc: `metrics` gave tracebacks for both."""
    run_dir = _cli_run(tiny_config_file, tmp_path)
    bad = tmp_path / "bad-manifest"
    shutil.copytree(run_dir, bad)
    (bad / "manifest.json").write_text("{oops")
    r = runner.invoke(app, ["metrics", str(bad)])
    assert r.exit_code == 2 and "manifest.json: not valid JSON" in r.output
    for text, kind in (("[1, 2]", "list"), ('"x"', "str")):  # issue 25: tracebacks
        (bad / "manifest.json").write_text(text)
        for command in ("metrics", "plot"):
            r = runner.invoke(app, [command, str(bad)])
            assert r.exit_code == 2, (command, r.output)
            assert f"manifest.json: a JSON object expected, got a {kind}" in r.output
    cut = tmp_path / "bad-manifest-cut-log"  # salvage refuses before it touches the log
    shutil.copytree(bad, cut)
    log = (run_dir / "log.mcap").read_bytes()
    (cut / "log.mcap").write_bytes(log[: len(log) // 2])
    r = runner.invoke(app, ["salvage", str(cut)])
    assert r.exit_code == 2 and "a JSON object expected" in r.output
    assert (cut / "log.mcap").read_bytes() == log[: len(log) // 2]
    assert not (cut / "log.damaged.mcap").exists()
    half = tmp_path / "half-log"
    shutil.copytree(run_dir, half)
    data = (run_dir / "log.mcap").read_bytes()
    (half / "log.mcap").write_bytes(data[: len(data) // 2])
    before = (half / "metrics.json").read_text()
    r = subprocess.run([CLHBVS, "metrics", str(half)], capture_output=True, text=True)
    assert r.returncode == 0 and "Traceback" not in r.stderr
    assert "damaged" in r.stderr and "not rewritten" in r.stderr
    m = json.loads(r.stdout)
    assert 0 < m["n_ticks"] < json.loads(before)["n_ticks"]  # what the salvage recovered
    assert (half / "metrics.json").read_text() == before  # left as it was


def test_compare_warns_about_a_run_that_does_not_cover_its_experiment(tmp_path):
    """Issue 16 item 9: compare mixed a 49-s interrupted run with a 100-s one without a word."""
    import time

    cfg = write_cfg(tmp_path, tiny_dict())
    full = (
        subprocess.run(
            [CLHBVS, "run", str(cfg), "-q", "--no-rerun", "--runs-dir", str(tmp_path / "a")],
            capture_output=True,
            text=True,
            check=True,
        )
        .stdout.strip()
        .splitlines()[-1]
    )
    proc = subprocess.Popen(  # paced at real time, stopped ≈ 1 s in
        [
            CLHBVS,
            "run",
            str(cfg),
            "-q",
            "--no-rerun",
            "--realtime",
            "--runs-dir",
            str(tmp_path / "b"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    for _ in range(300):
        if list((tmp_path / "b").glob("*/log.mcap")):
            break
        time.sleep(0.05)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    short = proc.communicate(timeout=60)[0].strip().splitlines()[-1]
    assert proc.returncode == 130
    res = runner.invoke(app, ["compare", full, short, "--out", str(tmp_path / "cmp")])
    assert res.exit_code == 0, res.output
    name = Path(short).name
    assert f"warning: {name} covers 0–" in res.output and "(status interrupted)" in res.output
    assert Path(full).name not in res.output.split("warning:")[1].split("\n")[0]


@pytest.mark.parametrize("address", ["127.0.0.1:{free}", "ray://127.0.0.1:{free}", "nonsense"])
def test_an_unreachable_ray_cluster_is_an_error_not_a_long_retry(tmp_path, address):
    """16.5: Ray retried an unreachable --address for > 90 s. Now a TCP probe first: exit 2 with
    the address named (a refused port answers at once; an unrouted one after 5 s)."""
    from clhbvs.viewer import free_port

    spec = {"base": str(PAPER), "name": "r", "set": ["duration_s=0.5"], "grid": {"seed": [0]}}
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(spec))
    address = address.format(free=free_port())
    res = runner.invoke(
        app,
        ["sweep", str(p), "--backend", "ray", "--address", address, "--out", str(tmp_path / "o")],
    )
    assert res.exit_code == 2, res.output
    assert f"--address {address}" in res.output or f"--address {address!r}" in res.output
    assert "Traceback" not in res.output


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
        return True
    except ProcessLookupError:
        return False


def _sigterm_at(cmd: list[str], at: float) -> tuple[int, str, bool]:
    """Run ``cmd`` in its own process group, SIGTERM it after ``at`` s: (exit code, stderr,
    whether anything of its group outlived it by 5 s — then it is killed)."""
    import time

    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(at)
    proc.send_signal(signal.SIGTERM)
    code, err = proc.wait(timeout=60), proc.stderr.read()
    t0 = time.monotonic()
    while _group_alive(proc.pid) and time.monotonic() - t0 < 5.0:
        time.sleep(0.05)
    left = _group_alive(proc.pid)
    if left:
        os.killpg(proc.pid, signal.SIGKILL)
    return code, err, left


def test_sigterm_at_random_instants_of_a_sweep(tmp_path):
    """16 (signal test): SIGTERM at 5 seeded instants of `clhbvs sweep -j 2` (start-up, the pool,
    the jobs, the report): exit 130 (or 0 once done), no process of its group survives it, every
    job directory left is complete or absent, and the same command then finishes the sweep."""
    import time

    d = tiny_dict()
    d["duration_s"] = 3.0
    base = write_cfg(tmp_path, d, "base.yaml")
    spec = {"base": str(base), "name": "sig", "grid": {"seed": [0, 1, 2]}}
    sweep = write_cfg(tmp_path, spec, "sweep.yaml")
    t0 = time.monotonic()
    ref = [CLHBVS, "sweep", str(sweep), "--out", str(tmp_path / "ref"), "-j", "2", "--no-plots"]
    subprocess.run(ref, check=True, capture_output=True)
    life = time.monotonic() - t0
    for k, at in enumerate(np.random.default_rng(7).uniform(0.0, 1.1 * life, 5)):
        out = tmp_path / f"s{k}"
        cmd = [CLHBVS, "sweep", str(sweep), "--out", str(out), "-j", "2", "--no-plots"]
        code, err, left = _sigterm_at(cmd, at)
        assert not left, (at, "a process outlived the sweep")
        assert "Traceback" not in err, err
        assert code in (130, 0, -signal.SIGTERM), (at, life, code, err)
        for job in out.glob("jobs/*/"):
            if (job / "metrics.json").exists():
                status = json.loads((job / "metrics.json").read_text())["status"]
                assert status in ("completed", "interrupted"), (at, status)
        again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert again.returncode == 0, again.stderr
        rows = (out / "sweep.csv").read_text().splitlines()[1:]
        assert len(rows) == 3 and all(",completed," in r for r in rows), rows


def test_sigterm_at_random_instants_of_plot(tmp_path, tiny_config_file):
    """16 (signal test): SIGTERM at 5 seeded instants of `clhbvs plot` (loading the log, the
    figure workers, Table I): exit 130 (or 0 once done), no worker survives, and the run's own
    files are untouched."""
    import time

    run_dir = _cli_run(tiny_config_file, tmp_path)
    before = {f: (run_dir / f).read_bytes() for f in ("log.mcap", "metrics.json", "manifest.json")}
    t0 = time.monotonic()
    subprocess.run([CLHBVS, "plot", str(run_dir)], check=True, capture_output=True)
    life = time.monotonic() - t0
    for at in np.random.default_rng(11).uniform(0.0, 1.1 * life, 5):
        code, err, left = _sigterm_at([CLHBVS, "plot", str(run_dir)], at)
        assert not left, (at, "a figure worker outlived plot")
        assert "Traceback" not in err, err
        assert code in (130, 0, -signal.SIGTERM), (at, life, code, err)
        assert {f: (run_dir / f).read_bytes() for f in before} == before


def test_a_sigterm_that_a_library_wraps_in_its_own_error_still_exits_130_quietly():
    """A SIGTERM whose SystemExit a library turns into an error of its own (pydantic-core does,
    building a schema inside an import: `clhbvs plot` stopped there printed a SchemaError's
    traceback) ends the command with 130 and no traceback; without a SIGTERM the same error is
    still the error it is."""
    script = (
        "import os, signal, sys, time\n"
        "from clhbvs.cli import _App\n"
        "app = _App()\n"
        "@app.command()\n"
        "def f() -> None:\n"
        "    try:\n"
        "        if os.environ.get('STOP'):\n"
        "            os.kill(os.getpid(), signal.SIGTERM)\n"
        "            time.sleep(30)\n"
        "        raise ValueError('no stop')\n"
        "    except BaseException as exc:\n"
        "        raise RuntimeError('a library error') from exc\n"
        "app()\n"
    )
    stopped = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "STOP": "1"},
    )
    assert (stopped.returncode, stopped.stderr) == (130, ""), stopped.stderr
    plain = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=60
    )
    assert plain.returncode == 1 and "RuntimeError: a library error" in plain.stderr


class _FullDisk:
    """A file that takes ``room`` bytes, then fails every write as a full disk does."""

    def __init__(self, f, room: int):
        self.f, self.room = f, room

    def write(self, data) -> int:
        import errno

        if len(data) > self.room:
            self.room = 0
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(data)
        return self.f.write(data)

    def __getattr__(self, name):
        return getattr(self.f, name)


def test_a_full_disk_stops_the_run_cleanly(tmp_path, monkeypatch, tiny_config_file):
    """16.7: a full disk gave a traceback and a manifest left `running`. Now the run stops, the
    manifest says failed with the cause, the CLI names the directory and salvage (exit 1), no temp
    file is left, and the log, cut where the disk filled, is salvageable."""
    import clhbvs.runner as runner_mod

    room = (_cli_run(tiny_config_file, tmp_path / "whole") / "log.mcap").stat().st_size // 2

    class FullLog(runner_mod.McapLog):
        @staticmethod
        def _open(path):
            return _FullDisk(open(path, "wb"), room)  # the disk fills half-way through the log

    monkeypatch.setattr(runner_mod, "McapLog", FullLog)
    runs = tmp_path / "runs"
    res = runner.invoke(
        app, ["run", str(tiny_config_file), "--runs-dir", str(runs), "-q", "--no-rerun"]
    )
    assert res.exit_code == 1, res.output
    (run,) = runs.iterdir()
    assert "the disk is full" in res.output and f"clhbvs salvage {run}" in res.output
    assert "Traceback" not in res.output
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["status"] == "failed" and "disk full" in manifest["reason"]
    assert not [p.name for p in run.iterdir() if p.name.startswith(".")]  # no temp files
    monkeypatch.undo()
    res = runner.invoke(app, ["salvage", str(run)])
    assert res.exit_code == 0 and "recovered" in res.output, res.output
    assert len(read_log(run / "log.mcap")["/clhbvs/tick"]["t"]) > 10


def test_a_read_only_runs_directory_exits_2(tmp_path, monkeypatch, tiny_config_file):
    """16.8: a read-only runs directory (checked by hand on a read-only tmpfs: root ignores
    file modes, so here Path.mkdir fails as it does there)."""
    import errno

    real_mkdir = Path.mkdir

    def read_only(self, *a, **kw):
        if tmp_path / "ro" in (self, *self.parents):
            raise OSError(errno.EROFS, "Read-only file system", str(self))
        return real_mkdir(self, *a, **kw)

    monkeypatch.setattr(Path, "mkdir", read_only)
    for runs in (tmp_path / "ro", tmp_path / "ro" / "sub"):
        res = runner.invoke(app, ["run", str(tiny_config_file), "--runs-dir", str(runs), "-q"])
        assert res.exit_code == 2 and f"--runs-dir {runs}" in res.output, res.output
        assert "Read-only file system" in res.output and "Traceback" not in res.output


@pytest.mark.parametrize("command", ["design", "calibrate"])
def test_an_out_where_nothing_can_be_written_is_refused_before_the_work(command, tmp_path):
    """Issue 25: `design`/`calibrate --out` on an unwritable place failed only after minutes of
    work. /proc takes no new files (even for root): exit 2 at once, naming the place."""
    r = runner.invoke(app, [command, str(PAPER), "--out", "/proc/clhbvs-out.yaml"])
    assert r.exit_code == 2, r.output
    assert "--out /proc/clhbvs-out.yaml: cannot write in /proc" in r.output
    assert "Traceback" not in r.output


def test_sigterm_stops_compare_and_its_baselines(tmp_path):
    """Issue 25 item 16: SIGTERM while compare runs its first baseline ended that baseline and
    then ran the next to its end, exit 0. Now: the baseline ends interrupted (its directory
    complete), compare exits 130 without starting another, and the same command resumes."""
    import time

    d = tiny_dict()
    d["duration_s"] = 20.0
    runs = tmp_path / "runs"
    run_dir = _cli_run(write_cfg(tmp_path, d, "t.yaml"), runs)
    before = set(runs.iterdir())
    proc = subprocess.Popen(
        [CLHBVS, "compare", str(run_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True,
    )  # fmt: skip
    try:
        for _ in range(6000):  # the first baseline's directory, with its manifest
            new = [p for p in runs.iterdir() if p not in before and (p / "manifest.json").exists()]
            if new or proc.poll() is not None:
                break
            time.sleep(0.01)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, (proc.returncode, err)
    assert "Traceback" not in err and "interrupted" in err, err
    new = [p for p in runs.iterdir() if p not in before]
    assert len(new) == 1, new  # the second baseline never started
    assert json.loads((new[0] / "manifest.json").read_text())["status"] == "interrupted"
    again = subprocess.run([CLHBVS, "compare", str(run_dir)], capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("ran ") == 2, again.stdout  # the interrupted one is not reused


def test_a_closed_stdout_is_refused_before_any_work(tiny_config_file, tmp_path):
    """`clhbvs run … >&-`: nowhere to print the run's directory. Exit 2 saying so, nothing
    made (it used to run, print nothing and exit 0, the directory's name lost)."""
    runs = tmp_path / "runs"
    cmd = [CLHBVS, "run", str(tiny_config_file), "--runs-dir", str(runs), "-q", "--no-rerun"]
    res = subprocess.run(
        cmd, preexec_fn=lambda: os.close(1), stderr=subprocess.PIPE, text=True, timeout=120
    )
    assert res.returncode == 2 and "standard output is closed" in res.stderr
    assert not runs.exists()


def test_a_salvaged_log_keeps_a_chunk_for_each_intact_chunk(run20, tmp_path):
    """salvage wrote everything it recovered into ≈ 1 MiB chunks (5 for a cut 100-s log): one
    bit flipped later in the copy lost up to 15 s. Now the copy has a chunk for each intact one
    of the source (one a simulated second), so a flip in it costs one chunk."""
    from mcap.reader import make_reader

    from clhbvs.recording.salvage import salvage

    src = tmp_path / "cut.mcap"
    data = (run20 / "log.mcap").read_bytes()
    src.write_bytes(data[: int(0.8 * len(data))])
    first = salvage(src, tmp_path / "s1.mcap")
    with open(tmp_path / "s1.mcap", "rb") as f:
        indexes = make_reader(f).get_summary().chunk_indexes
    assert len(indexes) == first.chunks_ok >= 5
    copy = bytearray((tmp_path / "s1.mcap").read_bytes())
    middle = indexes[len(indexes) // 2]
    copy[middle.chunk_start_offset + middle.chunk_length // 2] ^= 0x40  # inside its data
    (tmp_path / "flipped.mcap").write_bytes(bytes(copy))
    again = salvage(tmp_path / "flipped.mcap", tmp_path / "s2.mcap")
    assert again.chunks_bad == 1 and again.chunks_ok == first.chunks_ok - 1


def _ray_sweep(tmp_path, name):
    d = tiny_dict()
    d["duration_s"] = 90.0  # ≈ 6 s a job: a SIGTERM lands in one, not between
    d["trajectory"]["waypoints"][-1]["t_s"] = 90.0
    base = write_cfg(tmp_path, d, f"{name}-base.yaml")
    spec = {"base": str(base), "name": name, "grid": {"seed": list(range(8))}}
    sweep = write_cfg(tmp_path, spec, f"{name}.yaml")
    cmd = [CLHBVS, "sweep", str(sweep), "--out", str(tmp_path / name), "-j", "2", "--no-plots",
           "--backend", "ray"]  # fmt: skip
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    lines = []
    for line in proc.stderr:  # stopped once a first job is done …
        lines.append(line)
        if "completed" in line:
            break
    import time

    first = set(_job_states(tmp_path / name))  # the first two (they end together) …
    t0 = time.monotonic()  # … and one started after them, running
    while time.monotonic() - t0 < 60:
        later = {k: v for k, v in _job_states(tmp_path / name).items() if k not in first}
        if "running" in later.values():
            break
        time.sleep(0.05)
    return proc, lines, tmp_path / name


def _job_states(out: Path) -> dict[str, str]:
    states = {}
    for m in (out / "jobs").glob("*/manifest.json"):
        try:
            states[m.parent.name] = json.loads(m.read_text())["status"]
        except (OSError, ValueError, KeyError):
            pass  # being written
    return states


def _ray_job_workers(marks=(b"ray::_ray_job",)) -> list[int]:
    return [
        int(p.parent.name)
        for p in Path("/proc").glob("[0-9]*/cmdline")
        if _alive(int(p.parent.name)) and any(m in _read(p) for m in marks)
    ]


RAY_PROCESSES = (b"ray::", b"raylet", b"gcs_server", b"clhbvs.reaper")


def _read(p: Path) -> bytes:
    try:
        return p.read_bytes()
    except OSError:
        return b""


def test_sigterm_and_sigkill_to_a_ray_sweep(tmp_path):
    """Ray's own SIGTERM handler dumped a C++ stack and exited 1, leaving its jobs `running`;
    after SIGKILL its workers simulated on until Ray noticed (≈ 60 s). Now SIGTERM cancels the
    jobs as Ctrl-C does (each ends `interrupted`), exit 130 with the resume line; after
    SIGKILL the job workers end with their raylet (Ray's fate sharing), within seconds, and so
    do Ray's idle node agents (≈ 40–60 s on their own), killed by clhbvs/reaper.py."""
    import time

    proc, _, out = _ray_sweep(tmp_path, "rterm")
    proc.send_signal(signal.SIGTERM)
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 130, err
    assert "the same command resumes" in err and "SIGTERM received" not in err
    states = list(_job_states(out).values())
    assert states and "running" not in states and "interrupted" in states, states
    assert len(states) < 8  # the jobs not yet started were cancelled
    proc, _, out = _ray_sweep(tmp_path, "rkill")
    assert _ray_job_workers()
    proc.kill()  # the sweep alone, as the OOM killer would
    proc.wait(timeout=30)
    t0 = time.monotonic()
    while _ray_job_workers(RAY_PROCESSES) and time.monotonic() - t0 < 20:
        time.sleep(0.1)
    assert not _ray_job_workers(RAY_PROCESSES), "Ray's processes outlived the sweep"


def test_a_runs_git_queries_take_no_index_lock(monkeypatch):
    """A run asks git for its commit, status and diff. `git status` refreshes the index under
    .git/index.lock; a run killed meanwhile (a sweep's group SIGKILLed) left the lock and the
    user's next git command refused to run. Every query is made with --no-optional-locks."""
    import clhbvs.rundir as rundir

    calls = []
    real = subprocess.run

    def spy(cmd, *args, **kwargs):
        calls.append(cmd)
        return real(cmd, *args, **kwargs)

    monkeypatch.setattr(rundir.subprocess, "run", spy)
    info = rundir._git_info()
    assert info["commit"] and len(calls) >= 2
    assert all(c[:2] == ["git", "--no-optional-locks"] for c in calls), calls


def test_the_reaper_kills_what_it_saw_under_its_root_when_its_stdin_ends():
    """clhbvs/reaper.py: a process tree under ROOT; the reaper's stdin closed without `done`
    kills the descendants it saw even after ROOT died (they are init's then); `done` kills
    nothing."""
    import time

    def tree():
        root = subprocess.Popen([sys.executable, "-c", (
            "import subprocess, sys, time\n"
            "c = subprocess.Popen(['sleep', '120'])\n"
            "print(c.pid, flush=True)\n"
            "time.sleep(120)\n"
        )], stdout=subprocess.PIPE, text=True)  # fmt: skip
        return root, int(root.stdout.readline())

    for word, killed in ((b"", True), (b"done", False)):
        root, child = tree()
        reaper = subprocess.Popen(
            [sys.executable, "-m", "clhbvs.reaper", str(root.pid)], stdin=subprocess.PIPE
        )
        time.sleep(1.5)  # it has seen the tree
        root.kill()
        root.wait()
        reaper.communicate(word, timeout=30)
        assert _wait_gone([child], timeout=5 if killed else 0.5) == ([] if killed else [child])
        if not killed:
            os.kill(child, signal.SIGKILL)


def test_a_signal_while_a_jobs_logs_open_ends_it_interrupted_not_running(tmp_path, monkeypatch):
    """A sweep job's worker is told to stop (Ray's cancel: SIGINT) just after its manifest says
    `running`, while its logs open: the run takes the signal as it takes one mid-run — it ends
    `interrupted` at its first tick, its directory complete — instead of a KeyboardInterrupt
    that left the manifest saying `running` (test_sigterm_and_sigkill_to_a_ray_sweep, loaded)."""
    from clhbvs import runner
    from clhbvs.config_io import build_config
    from clhbvs.setup import build_setup

    opened = runner._open_logs

    def open_then_signalled(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # delivered here, before the loop's first tick
        return opened(*args, **kwargs)

    monkeypatch.setattr(runner, "_open_logs", open_then_signalled)
    cfg = build_config(tiny_dict(), str(tmp_path))
    job = tmp_path / "job"
    metrics = runner.run_into_dir(cfg, build_setup(cfg), job)
    manifest = json.loads((job / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and metrics["status"] == "interrupted"
    assert "SIGINT" in manifest["reason"] and (job / "log.mcap").is_file()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
