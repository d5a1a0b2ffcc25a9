"""Sweeps: job expansion, content-hash ids, resume after a kill, failures, Ray = processes."""

import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import PAPER, ROOT

from clhbvs.camera import theta_from_D
from clhbvs.config import ConfigError
from clhbvs.config_io import load_config
from clhbvs.report.sweep_report import aggregate
from clhbvs.setup import build_setup
from clhbvs.sweep import load_sweep, read_walls, run_sweep

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures

CLHBVS = str(Path(sys.executable).with_name("clhbvs"))


def sweep_file(tmp_path, n=2, grid=(0.0, 0.5), extra=None, duration=2.0) -> Path:
    spec = {
        "base": str(PAPER),
        "name": "t",
        "seed": 3,
        "set": [f"duration_s={duration}", "estimator.t_e_s=1.5", "estimator.tau_d_s=1.5"],
        "grid": {"camera.pixel_noise_std_px": list(grid), **(extra or {})},
        "random": {
            "n": n,
            "draws": {
                "estimator.theta0": {"kind": "theta_relative_error", "low": 0.2, "high": 0.6},
                "seed": {"kind": "integer", "low": 0, "high": 1000},
            },
        },
    }
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(spec))
    return p


def test_expansion_is_deterministic_with_content_ids(tmp_path):
    p = sweep_file(tmp_path, n=3)
    _, jobs = load_sweep(p)
    _, again = load_sweep(p)
    assert len(jobs) == 2 * 3 and [j.id for j in jobs] == [j.id for j in again]
    assert len({j.id for j in jobs}) == 6
    theta = theta_from_D(build_setup(load_config(PAPER)).world.D)
    for j in jobs:
        rel = np.linalg.norm(np.array(j.overrides["estimator.theta0"]) - theta) / np.linalg.norm(
            theta
        )
        assert 0.2 - 1e-9 <= rel <= 0.6 + 1e-9
        assert j.config["camera"]["pixel_noise_std_px"] == j.overrides["camera.pixel_noise_std_px"]


def test_bad_sweep_files(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_sweep(tmp_path / "nope.yaml")
    p = tmp_path / "b.yaml"
    p.write_text(yaml.safe_dump({"base": str(PAPER), "grid": {"estimator.kapa": [1]}}))
    with pytest.raises(ConfigError, match="estimator.kapa: unknown field"):
        load_sweep(p)
    p.write_text(
        yaml.safe_dump(
            {"base": str(PAPER), "random": {"n": 1, "draws": {"seed": {"kind": "gaussian"}}}}
        )
    )
    with pytest.raises(ConfigError, match="unknown kind"):
        load_sweep(p)


@pytest.mark.parametrize(
    "extra, message",
    [
        (  # a case's field swept by the grid too: both cases would run at the grid's 0.5 px
            {
                "cases": {
                    "low": ["camera.pixel_noise_std_px=0.0"],
                    "high": ["camera.pixel_noise_std_px=2.0"],
                },
                "grid": {"camera.pixel_noise_std_px": [0.5]},
            },
            r"cases\.(low|high): camera.pixel_noise_std_px is swept by the grid or the draws too",
        ),
        (
            {"cases": {1: ["seed=1"], "1": ["seed=2"]}},
            "cases: '1' named twice",
        ),
        (
            {"random": {"n": 2, "draws": {"duration_s": {"kind": "uniform", "low": 2, "high": 1}}}},
            r"random.draws.duration_s: low \(2\) above high \(1\)",
        ),
        (
            {"random": {"n": 2, "draws": {"seed": {"kind": "integer", "low": 3, "high": 3}}}},
            "random.draws.seed: integer draws need whole low < high",
        ),
        (
            {
                "random": {
                    "n": 2,
                    "draws": {"duration_s": {"kind": "normal", "mean": float("nan"), "std": 1}},
                }
            },
            "random.draws.duration_s.mean: a finite number, got nan",
        ),
        (
            {"random": {"n": 2, "draws": {"duration_s": {"kind": "normal", "mean": 5, "std": -1}}}},
            "random.draws.duration_s.std: ≥ 0, got -1",
        ),
        (
            {
                "random": {
                    "n": 1,
                    "draws": {
                        "estimator.theta0": {"kind": "normal", "mean": 0, "std": 1, "size": 10**8}
                    },
                }
            },
            r"random.draws.estimator.theta0.size: a whole number in \[1, 1000\]",
        ),
    ],
)
def test_a_sweep_that_would_mislabel_or_crash_is_refused(tmp_path, extra, message):
    """Issue 25, items 19 and 21: refused before any job runs, naming the field (ConfigError:
    exit 2 at the command line)."""
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump({"base": str(PAPER), "name": "s", **extra}))
    with pytest.raises(ConfigError, match=message):
        load_sweep(p)


def test_resume_after_kill_runs_only_unfinished_jobs(tmp_path):
    p = sweep_file(tmp_path, n=3)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [CLHBVS, "sweep", str(p), "--out", str(out), "--workers", "1", "--no-plots"],
        stderr=subprocess.PIPE,
        text=True,
    )
    finished = 0
    for line in proc.stderr:
        if line.startswith("["):
            finished += 1
            if finished == 2:
                break
    proc.kill()
    proc.wait(timeout=30)
    _, jobs = load_sweep(p)
    done_before = {j.id for j in jobs if (out / "jobs" / j.id / "metrics.json").is_file()}
    assert 2 <= len(done_before) < len(jobs)
    stamps = {i: (out / "jobs" / i / "metrics.json").stat().st_mtime_ns for i in done_before}
    (killed,) = read_walls(out)  # the killed invocation's time, to its last finished job
    assert 2 <= killed["jobs_run"] <= len(done_before) and killed["workers"] == 1
    t0 = time.perf_counter()
    _, ran = run_sweep(p, out, workers=2)
    took = time.perf_counter() - t0
    assert set(ran) == {j.id for j in jobs} - done_before
    for i, st in stamps.items():  # finished jobs are neither rerun nor overwritten
        assert (out / "jobs" / i / "metrics.json").stat().st_mtime_ns == st
    assert read_walls(out)[0] == killed
    resumed = read_walls(out)[1]
    assert resumed["jobs_run"] == len(ran) and 0 < resumed["wall_s"] <= took
    models = [ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if "model name" in ln]
    assert resumed["machine"] == killed["machine"]  # the machine that ran them: its CPUs, model
    assert resumed["machine"].startswith(f"{os.cpu_count()} × {models[0] if models else ''}")
    _, ran = run_sweep(p, out, workers=2)
    assert ran == [] and len(read_walls(out)) == 2  # nothing run, nothing timed
    rows, summ = aggregate(out)
    assert len(rows) == len(jobs) and all(r["status"] == "completed" for r in rows)
    assert {s["value"] for s in summ} == {"0.0", "0.5"}
    for f in (
        "sweep.csv",
        "summary.md",
        "theta_error_bands.png",
        "final_error_and_convergence.png",
        "error_vs_bound.png",  # the 0.5-px jobs have a Cramér–Rao bound
    ):
        assert (out / f).is_file()
    assert all(
        (r["theta_crlb_rel"] is None) == (r["camera.pixel_noise_std_px"] == 0.0) for r in rows
    )


def test_a_failed_job_is_recorded_and_does_not_stop_the_others(tmp_path):
    p = sweep_file(tmp_path, n=1, grid=(0.0,), extra={"estimator.gamma": [0.4, 1.0e5]})
    out = tmp_path / "out"
    jobs, ran = run_sweep(p, out, workers=2)
    assert len(ran) == 2
    rows, _ = aggregate(out, plots=False)
    status = sorted(r["status"] for r in rows)
    assert status == ["completed", "failed"]


def test_a_job_refused_at_set_up_is_recorded_once_with_its_reason(tmp_path):
    """A case whose camera does not see the tag at the start fails at set-up: its job
    directory says failed with the refusal (sweep.csv too), and a resume does not run it
    again."""
    spec = {
        "base": str(PAPER),
        "name": "t",
        "seed": 0,
        "cases": {
            "behind": ["camera.position_m=[-1.5, 0.0, 0.5]", "duration_s=1.0"],
            "fine": ["duration_s=1.0"],
        },
    }
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    _, ran = run_sweep(p, out, workers=1)
    assert len(ran) == 2
    rows, _ = aggregate(out, plots=False)
    behind = next(r for r in rows if r["case"] == "behind")
    assert behind["status"] == "failed"
    assert behind["reason"].startswith("set-up: robot.q0: the tag is not in view"), behind
    m = json.loads((out / "jobs" / behind["job_id"] / "metrics.json").read_text())
    assert m["status"] == "failed" and m["reason"] == behind["reason"]
    with open(out / "sweep.csv", encoding="utf-8") as f:
        assert (
            "set-up: robot.q0"
            in next(r for r in csv.DictReader(f) if r["case"] == "behind")["reason"]
        )
    _, ran = run_sweep(p, out, workers=1)
    assert ran == []


def test_ray_backend_matches_processes(tmp_path):
    pytest.importorskip("ray")
    p = sweep_file(tmp_path, n=2, duration=1.0)
    run_sweep(p, tmp_path / "proc", workers=2)
    run_sweep(p, tmp_path / "ray", workers=2, backend="ray")
    aggregate(tmp_path / "proc", plots=False)
    aggregate(tmp_path / "ray", plots=False)
    a = (tmp_path / "proc" / "sweep.csv").read_text()
    b = (tmp_path / "ray" / "sweep.csv").read_text()
    assert a == b and len(list(csv.reader(a.splitlines()))) == 1 + 4
    for job in json.loads((tmp_path / "proc" / "sweep.json").read_text())["jobs"]:
        assert (tmp_path / "proc" / "jobs" / job["id"] / "log.mcap").read_bytes() == (
            tmp_path / "ray" / "jobs" / job["id"] / "log.mcap"
        ).read_bytes()


def test_summary_counts_converged_jobs(tmp_path):
    """Convergence times are summarised over the jobs that converged, and say how many."""
    from clhbvs.report.sweep_report import summary, write_summary

    def row(noise, err, t_conv):
        return {
            "camera.pixel_noise_std_px": noise,
            "status": "completed",
            "theta_rel_error_final": err,
            "theta_convergence_time_s": t_conv,
            "success": err < 0.01,
        }

    rows = [row(0.0, 1e-9, 12.0), row(0.0, 1e-9, 14.0), row(1.0, 0.05, None), row(1.0, 0.002, 30.0)]
    rows.append(row(2.0, 0.2, None))
    summ = summary(rows, ["camera.pixel_noise_std_px"])
    by = {s["value"]: s for s in summ}
    assert by["0.0"]["converged"] == 2 and by["0.0"]["convergence_time_median_s"] == 13.0
    assert by["1.0"]["converged"] == 1 and by["1.0"]["success_rate"] == 0.5
    write_summary(summ, tmp_path / "s.md")
    lines = (tmp_path / "s.md").read_text().splitlines()
    assert lines[2].endswith("| 13 [12.5, 13.5] (n = 2) |")
    assert lines[3].endswith("| 30 [30, 30] (n = 1) |")
    assert lines[4].endswith("| 20 % [20, 20] | — (none) |")


def test_job_dirs_of_another_sweep_version_are_reported_and_kept(tmp_path):
    """Changing the sweep file changes the job ids: the old job dirs are named, not reused."""
    from typer.testing import CliRunner

    from clhbvs.cli import app

    spec = {"base": str(PAPER), "name": "v", "set": ["duration_s=0.5"], "grid": {"seed": [1]}}
    p, out = tmp_path / "v.yaml", tmp_path / "out"
    p.write_text(yaml.safe_dump(spec))
    cli = CliRunner()
    args = ["sweep", str(p), "--out", str(out), "--workers", "1", "--no-plots"]
    res = cli.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "warning" not in res.output
    (old,) = [d.name for d in (out / "jobs").iterdir()]
    spec["set"] = ["duration_s=0.6"]
    p.write_text(yaml.safe_dump(spec))
    res = cli.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "warning: 1 job directories" in res.output and "left out of sweep.csv" in res.output
    assert (out / "jobs" / old / "metrics.json").is_file()  # kept
    assert old not in (out / "sweep.csv").read_text()


def test_summary_joint_cells_and_tracking_medians(tmp_path):
    """Two axes besides seed: the marginals, then every joint cell over its seeds, each with
    median [IQR] of the tracking metrics (lengths in mm)."""
    from clhbvs.report.sweep_report import summary, write_summary

    rows = []
    for kind in ("composite", "fixed"):
        for through in ("reference", "truth"):
            for seed in range(3):
                rows.append(
                    {
                        "estimator.kind": kind,
                        "trajectory.desired_through": through,
                        "seed": seed,
                        "status": "completed",
                        "theta_rel_error_final": 0.01 * (seed + 1),
                        "theta_convergence_time_s": None,
                        "success": False,
                        "pixel_error_rms_steady": 0.3 + 0.1 * seed,
                        "depth_tracking_error_max_steady_m": 0.002 * (seed + 1)
                        + (0.01 if through == "reference" else 0.0),
                    }
                )
    axes = ["estimator.kind", "trajectory.desired_through", "seed"]
    summ = summary(rows, axes)
    cells = {
        s["value"]: s for s in summ if s["axis"] == "estimator.kind × trajectory.desired_through"
    }
    assert sorted(cells) == sorted(
        f'"{k}" · "{t}"' for k in ("composite", "fixed") for t in ("reference", "truth")
    )
    c = cells['"fixed" · "reference"']
    assert c["jobs"] == 3 and c["tracking"]["pixel_error_rms_steady"] == pytest.approx(
        (0.35, 0.4, 0.45)
    )
    write_summary(summ, tmp_path / "s.md")
    text = (tmp_path / "s.md").read_text()
    # no d34 or D error, CRLB, ratio to it, nuisance CRLB, θ_r in these rows
    cell = '| "fixed" · "reference" | — | — | — | — | — | — | 0.4 [0.35, 0.45]'
    assert "| estimator.kind × trajectory.desired_through " + cell in text
    assert "| — | 14 [13, 15] |" in text  # |z − z_d| median 14 mm [13, 15] for the reference cells


def test_cases_cross_the_grid_and_keep_their_identity(tmp_path):
    """Each case's overrides apply under the grid; two cases that resolve to the same config
    still get their own jobs; the case is an axis of the summary, in the file's order."""
    p = sweep_file(tmp_path, n=1, grid=(0.0,))
    spec = yaml.safe_load(p.read_text())
    spec["cases"] = {
        "ideal": ["trajectory.desired_through=truth"],
        "lab": ["camera.latency_s=0.05"],
        "same as ideal": ["trajectory.desired_through=truth"],
    }
    p.write_text(yaml.safe_dump(spec, sort_keys=False))
    _, jobs = load_sweep(p)
    assert [j.overrides["case"] for j in jobs] == ["ideal", "lab", "same as ideal"]
    assert len({j.id for j in jobs}) == 3
    assert jobs[0].config == jobs[2].config and jobs[0].config != jobs[1].config
    assert jobs[1].config["camera"]["latency_s"] == 0.05
    assert jobs[0].config["trajectory"]["desired_through"] == "truth"
    spec["cases"] = {"bad": "camera.latency_s=0.05"}
    p.write_text(yaml.safe_dump(spec))
    with pytest.raises(ConfigError, match="cases.bad"):
        load_sweep(p)


def test_effects_switch_on_one_after_the_other(tmp_path):
    """effects: "ideal" has every effect off, "+ e_i" the effects up to e_i on (the last is the
    base itself), a detour is the case after its effect plus its own set."""
    p = sweep_file(tmp_path, n=1, grid=(0.0,))
    spec = yaml.safe_load(p.read_text())
    spec["set"] += ["camera.latency_s=0.05", "robot.joint_noise_std_rad=0.0001"]
    spec["effects"] = {
        "desired": ["trajectory.desired_through=truth"],
        "latency": ["camera.latency_s=0.0"],
        "noise": ["robot.joint_noise_std_rad=0.0"],
    }
    spec["detours"] = {"untimed": {"after": "latency", "set": ["camera.timestamps=false"]}}
    p.write_text(yaml.safe_dump(spec, sort_keys=False))
    _, jobs = load_sweep(p)
    by = {j.overrides["case"]: j.config for j in jobs}
    assert list(by) == ["ideal", "+ desired", "+ latency", "(untimed)", "+ noise"]
    on = {
        c: (d["trajectory"]["desired_through"] != "truth", d["camera"]["latency_s"] > 0,
            d["robot"]["joint_noise_std_rad"] > 0, d["camera"]["timestamps"])
        for c, d in by.items()
    }  # fmt: skip
    assert on == {
        "ideal": (False, False, False, True),
        "+ desired": (True, False, False, True),
        "+ latency": (True, True, False, True),
        "(untimed)": (True, True, False, False),
        "+ noise": (True, True, True, True),
    }
    from clhbvs.report.sweep_report import collect

    out = tmp_path / "out"
    (out / "jobs").mkdir(parents=True)
    jobs_data = [{"id": j.id, "overrides": j.overrides} for j in jobs]
    (out / "sweep.json").write_text(json.dumps({"spec": spec, "jobs": jobs_data}))
    rows, axes = collect(out)  # the cases the effects make are the summary's first axis
    assert axes[0] == "case" and [r["case"] for r in rows] == list(by)
    for bad, message in [
        ({"cases": {"a": []}}, "give one"),
        ({"detours": {"x": {"after": "nope", "set": []}}}, "'nope' is not one of the effects"),
        ({"detours": {"x": {"after": "latency"}}}, "a mapping with after: and set:"),
    ]:
        p.write_text(yaml.safe_dump({**spec, **bad}, sort_keys=False))
        with pytest.raises(ConfigError, match=message):
            load_sweep(p)


@pytest.mark.parametrize(
    "path", sorted((ROOT / "configs" / "sweeps").rglob("*.yaml")), ids=lambda p: p.name
)
def test_every_shipped_sweep_loads(path):
    spec, jobs = load_sweep(path, None)
    n = spec.random.n if spec.random else 1
    cases = spec.case_sets()
    assert jobs and len(jobs) <= (len(cases) if cases else 1) * max(1, n) * int(
        np.prod([len(v) for v in spec.grid.values()])
    )


def test_the_summary_reports_the_efficiency_over_runs(tmp_path):
    """The efficiency of a group is the RMS of its runs' error-over-bound ratios with a bootstrap
    interval, not the median of the ratios."""
    from clhbvs.report.efficiency import rms_over_runs
    from clhbvs.report.sweep_report import summary, write_summary

    ratios = [0.5, 0.7, 0.9, 1.1, 2.5]
    rows = [
        {
            "seed": i,
            "status": "completed",
            "success": True,
            "theta_rel_error_final": 0.001,
            "theta_convergence_time_s": 10.0,
            "theta_error_over_bound": r,
        }
        for i, r in enumerate(ratios)
    ]
    summ = summary(rows, ["seed"])
    allrows = summary(rows, [])
    rms, lo, hi = allrows[0]["efficiency"]["theta_error_over_bound"]
    assert rms == pytest.approx(np.sqrt(np.mean(np.square(ratios)))) and lo < rms < hi
    assert rms > np.median(ratios)
    assert (rms, lo, hi) == rms_over_runs(ratios)
    write_summary(allrows + summ, tmp_path / "s.md")
    assert (
        f"| (all) | all | {rms:.3g} [{lo:.3g}, {hi:.3g}] | — |" in (tmp_path / "s.md").read_text()
    )


def test_a_damaged_job_log_leaves_its_curve_out_not_the_sweep(tmp_path, capsys):
    """25.21: one completed job's log damaged (cut short: RecordLengthLimitExceeded; or a byte
    flipped inside a chunk) crashed the aggregate. Its curve is now left out with a warning
    naming the log; the intact job's curve is its log's."""
    from conftest import ROOT

    from clhbvs.report.sweep_report import error_curves

    good = (ROOT / "tests/data/run-ae52dcc/log.mcap").read_bytes()
    flipped = bytearray(good)
    at = 8  # after the magic, records: opcode (1 byte), length (u64), content
    while good[at] != 0x06:  # to the first chunk
        at += 9 + int.from_bytes(good[at + 1 : at + 9], "little")
    flipped[at + 1000] ^= 0xFF  # inside the chunk's compressed records
    for name, data in (
        ("good", good),
        ("flipped", bytes(flipped)),
        ("cut", good[: len(good) // 2]),
    ):
        (tmp_path / "jobs" / name).mkdir(parents=True)
        (tmp_path / "jobs" / name / "log.mcap").write_bytes(data)
    rows = [{"job_id": n, "status": "completed"} for n in ("good", "flipped", "cut")]
    t, curves = error_curves(tmp_path, rows)
    assert curves[0] is not None and len(curves[0]) == len(t) > 0
    assert curves[1] is None and curves[2] is None
    err = capsys.readouterr().err
    assert "jobs/flipped/log.mcap is damaged" in err and "jobs/cut/log.mcap is damaged" in err


def test_summary_tables_keep_their_columns_when_a_header_or_case_holds_a_bar(tmp_path):
    """|z − z_d| in a header and a case named "a|b": escaped, so every row of a table has as
    many cells as its header (a Markdown reader splits on unescaped bars)."""
    import re

    from clhbvs.report.sweep_report import summary, write_summary

    rows = [
        {"case": name, "status": "completed", "theta_rel_error_final": 0.02,
         "theta_convergence_time_s": None, "success": False,
         "depth_tracking_error_max_steady_m": 0.004}
        for name in ("a|b", "plain")
    ]  # fmt: skip
    write_summary(summary(rows, ["case"]), tmp_path / "s.md")
    tables, width = [], None
    for line in (tmp_path / "s.md").read_text().splitlines():
        if not line.startswith("|"):
            width = None
            continue
        n = len(re.split(r"(?<!\\)\|", line)) - 2
        width = width or n
        tables.append(n == width)
    assert tables and all(tables)
    assert '| case | "a\\|b" |' in (tmp_path / "s.md").read_text()
