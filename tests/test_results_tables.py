"""Results as code: the docs' results tables are what their sweeps' committed CSVs generate."""

import json
import shutil

import numpy as np
import pytest
from conftest import ROOT
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.report import results, sweep_costs
from clhbvs.report.results import TABLES, Col, cell, doc_files, markers, rewrite


def test_every_committed_table_is_what_its_sweep_generates():
    assert rewrite(ROOT, check=True) == []


def test_every_table_is_in_the_docs_and_every_marker_is_a_table():
    found = [n for p in doc_files(ROOT) for n in markers(p.read_text(encoding="utf-8"))]
    names = [n for n in found if n != "end"]
    assert set(names) == {t.name for t in TABLES}
    assert found.count("end") == len(names)
    for t in TABLES:
        if isinstance(t, results.StudyTable):
            assert results.study_path(ROOT, t).is_file(), t.study
            continue
        source = (
            t.config if isinstance(t, (results.RunTable, results.CalibrationTable)) else t.sweep
        )
        assert (ROOT / source).is_file(), source
        assert (ROOT / results.RESULTS_DIR / f"{results.csv_name(t, ROOT)}.csv").is_file()


def test_a_cell_is_the_median_and_iqr_of_its_runs():
    values = [0.01, 0.02, 0.03, 0.04, float("nan")]  # a run without the metric is left out
    a = np.array(values[:4])
    q25, q50, q75 = np.percentile(a, [25, 50, 75])  # 0.0175, 0.025, 0.0325
    assert (q25, q50, q75) == pytest.approx((0.0175, 0.025, 0.0325))
    assert cell(Col("θ", "m", "%"), values) == "2.50 % [1.75, 3.25]"
    assert cell(Col("d", "m", "mm", "abs"), [-0.002, 0.004, -0.006]) == "4.00 mm [3.00, 5.00]"
    assert cell(Col("p", "m", "px", iqr=False), [0.3, 0.5]) == "0.400 px"
    assert cell(Col("z", "m", "mm"), [0.141]) == "141 mm [141, 141]"  # no trailing dot
    assert cell(Col("p", "m", "px"), []) == "—"
    assert cell(Col("z", "m", "mm", iqr=False), [1.1154]) == "1115 mm"  # not 1.12e+03


def test_an_efficiency_cell_is_the_rms_over_runs():
    r = [1.0, 2.0, 2.0, 4.0]
    text = cell(Col("eff", "m", stat="rms"), r)
    assert text.startswith(f"{np.sqrt(np.mean(np.square(r))):.2f} [")  # √6.25 = 2.50, not a median
    assert text.startswith("2.50 [")


def _copy_docs(tmp_path):
    shutil.copy(ROOT / "README.md", tmp_path)
    shutil.copytree(ROOT / "docs", tmp_path / "docs", ignore=shutil.ignore_patterns("*.png"))
    shutil.copytree(ROOT / "configs" / "sweeps", tmp_path / "configs" / "sweeps")
    return tmp_path


def test_results_check_names_a_table_that_differs_and_results_repairs_it(tmp_path, monkeypatch):
    root = _copy_docs(tmp_path)
    readme = root / "README.md"
    readme.write_text(readme.read_text(encoding="utf-8").replace("| 7 |", "| 8 |", 1), "utf-8")
    monkeypatch.chdir(root)
    out = CliRunner().invoke(app, ["results", "--check"])
    assert out.exit_code == 1 and "paper-methods" in out.output
    out = CliRunner().invoke(app, ["results"])
    assert out.exit_code == 0, out.output
    assert readme.read_text(encoding="utf-8") == (ROOT / "README.md").read_text(encoding="utf-8")


def test_a_marker_naming_no_table_exits_2_naming_the_file(tmp_path, monkeypatch):
    root = _copy_docs(tmp_path)
    (root / "docs" / "x.md").write_text("<!-- results:nope -->\n<!-- results:end -->\n", "utf-8")
    monkeypatch.chdir(root)
    out = CliRunner().invoke(app, ["results"])
    assert out.exit_code == 2 and "x.md" in out.output and "'nope'" in out.output


def test_sweeps_dir_takes_the_tables_columns_of_a_finished_sweep(tmp_path, monkeypatch):
    import csv
    import io

    root = _copy_docs(tmp_path)
    for table in {t.sweep: t for t in results.sweep_tables()}.values():  # two tables may share one
        dest = root / results.RESULTS_DIR / f"{results.sweep_name(table, ROOT)}.csv"
        src = dest.read_text("utf-8")
        rows = list(csv.DictReader(io.StringIO(src)))
        sweep = tmp_path / "sweeps" / results.sweep_name(table, ROOT)
        sweep.mkdir(parents=True, exist_ok=True)
        # a sweep.csv has more columns than the tables read, in its own order
        cols = ["extra", *reversed(list(rows[0]))]
        buf = io.StringIO()
        w = csv.DictWriter(buf, cols, lineterminator="\n")
        w.writeheader()
        w.writerows({"extra": "x", **r} for r in rows)
        (sweep / "sweep.csv").write_text(buf.getvalue(), "utf-8")
        dest.unlink()
    names = list(dict.fromkeys(results.sweep_name(t, ROOT) for t in results.sweep_tables()))
    for name, walls in zip(names, ([3600.0, 25.5], [60.0])):  # two sweeps timed, one resumed
        invocations = [{"started_utc": "2026-01-01T00:00:00+00:00", "workers": 2,
                        "jobs_run": 3, "wall_s": w} for w in walls]  # fmt: skip
        (tmp_path / "sweeps" / name / "wall.json").write_text(
            json.dumps({"invocations": invocations}), "utf-8"
        )
    (tmp_path / "sweeps" / names[2] / "wall.json").write_text("{not json", "utf-8")
    monkeypatch.chdir(root)
    out = CliRunner().invoke(app, ["results", "--sweeps-dir", str(tmp_path / "sweeps")])
    assert out.exit_code == 0, out.output
    assert (
        f"the tables' sweeps took 1h01m26s of wall time (2 sweeps, 3 invocations, from their "
        f"wall.json); not timed (no wall.json): {', '.join(names[2:])}\n"
    ) in out.output
    for table in results.sweep_tables():
        name = results.sweep_name(table, ROOT)
        got = (root / results.RESULTS_DIR / f"{name}.csv").read_text("utf-8")
        assert got == (ROOT / results.RESULTS_DIR / f"{name}.csv").read_text("utf-8"), name
    assert out.output.endswith(f"{len(TABLES)} tables, 0 rewritten\n")


def _timed_sweep(sweeps, name: str, rows: int, jobs_run: list[int], machine=None) -> None:
    """A finished sweep of ``rows`` jobs (its sweep.csv) and invocations running ``jobs_run``."""
    d = sweeps / name
    d.mkdir(parents=True)
    (d / "sweep.csv").write_text("job_id,status\n" + "x,completed\n" * rows, "utf-8")
    runs = [
        {"started_utc": f"2026-01-0{i + 1}T23:00:00+00:00", "workers": 1 + i, "jobs_run": n,
         "wall_s": 1000.0 * (i + 1) + 0.25, **({"machine": machine} if machine else {})}
        for i, n in enumerate(jobs_run)
    ]  # fmt: skip
    (d / "wall.json").write_text(json.dumps({"invocations": runs}), "utf-8")


def test_sweeps_dir_records_a_sweeps_cost_once_all_its_jobs_ran_timed(tmp_path, monkeypatch):
    """A finished sweep whose two invocations ran all 7 jobs gets its row (their walls added,
    the last one's date); one whose timed invocations ran 5 of its 7 keeps its committed row;
    the total counts the timed rows only."""
    from clhbvs.report.sweep_costs import STUDY

    root = _copy_docs(tmp_path)
    names = list(dict.fromkeys(results.sweep_name(t, ROOT) for t in results.sweep_tables()))
    files = list(dict.fromkeys(t.sweep for t in results.sweep_tables()))
    path = root / results.RESULTS_DIR / f"{STUDY}.json"
    committed = json.loads(path.read_text("utf-8"))["sweeps"]
    _timed_sweep(tmp_path / "sweeps", names[0], 7, [4, 3], "2 × Test CPU")
    _timed_sweep(tmp_path / "sweeps", names[1], 7, [5])
    monkeypatch.chdir(root)
    out = CliRunner().invoke(app, ["results", "--sweeps-dir", str(tmp_path / "sweeps")])
    assert out.exit_code == 0, out.output
    got = json.loads(path.read_text("utf-8"))["sweeps"]
    assert list(got) == names  # every table's sweep, in make results' order
    assert got[names[0]] == {
        "file": files[0], "jobs": 7, "workers": 2, "invocations": 2, "wall_s": 3000.5,
        "measured": "2026-01-02", "machine": "2 × Test CPU",
    }  # fmt: skip
    assert got[names[1]] == committed[names[1]]
    table = (root / "docs" / "usage.md").read_text("utf-8")
    assert f"| `{files[0]}` | 7 | 50m00s (2) | 857.3 s | 2026-01-02, 2 × Test CPU |" in table
    timed = [e for e in got.values() if "wall_s" in e]
    total = sum(e["wall_s"] for e in timed)
    jobs = sum(e["jobs"] for e in timed)
    what = f"all {len(got)}" if len(timed) == len(got) else f"{len(timed)} of {len(got)} timed"
    assert f"| **{what}** | {jobs} | **{sweep_costs.hms(total)}** | | |" in table
    assert f"{path}: refreshed" in out.output


def test_the_sweep_costs_name_every_tables_sweep_in_make_results_order():
    """The committed costs: a row for each sweep `make results` runs, in its order, and a
    timed one of as many jobs as the sweep's committed CSV has rows."""
    from clhbvs.report.sweep_costs import STUDY

    data = json.loads((ROOT / results.RESULTS_DIR / f"{STUDY}.json").read_text("utf-8"))
    csv_of = {t.sweep: results.sweep_name(t, ROOT) for t in results.sweep_tables()}
    assert [e["file"] for e in data["sweeps"].values()] == list(csv_of)
    for e in data["sweeps"].values():
        if "wall_s" in e:
            rows = results.read_rows(ROOT / results.RESULTS_DIR / f"{csv_of[e['file']]}.csv")
            assert e["jobs"] == len(rows), e["file"]


@pytest.mark.parametrize("args", [["--sweeps-dir", "/nonexistent"], []])
def test_results_outside_the_repository_or_with_a_missing_sweeps_dir_exits_2(
    args, tmp_path, monkeypatch
):
    if args:
        _copy_docs(tmp_path)
    monkeypatch.chdir(tmp_path)
    out = CliRunner().invoke(app, ["results", *args])
    assert out.exit_code == 2 and "error:" in out.output


def test_a_share_and_a_time_reached_count_their_runs():
    errs = [0.001, 0.02, 0.005, float("nan"), 0.5]
    assert cell(Col("ok", "m", stat="share", below=0.01), errs) == "2/5 (40 %)"
    times = [12.0, float("nan"), 14.0, 13.0, float("nan")]  # two never converged
    assert cell(Col("t", "m", stat="reached"), times) == "13.0 [12.5, 13.5] (n = 3)"
    assert cell(Col("t", "m", stat="reached"), [float("nan")] * 3) == "— (none)"


def test_a_column_can_take_another_rows_runs_and_show_an_efficiency_beside_its_median():
    """``take``: the cell is over the runs whose axis has the given value (a baseline beside a
    method, a noise level as a column); ``paren``: the RMS over those runs of a second metric."""
    from clhbvs.report.results import Table, render

    rows = [
        {"job_id": str(i), "status": "completed", "kind": k, "noise": n, "e": e, "r": r}
        for i, (k, n, e, r) in enumerate(
            [
                ("a", "0.5", 0.01, 1.0),
                ("a", "0.5", 0.03, 3.0),
                ("a", "1.0", 0.05, 1.0),
                ("b", "0.5", 0.20, 2.0),
                ("b", "0.5", 0.40, 2.0),
                ("b", "1.0", 0.60, None),
            ]
        )
    ]
    for r in rows:
        r.update({k: "" if v is None else str(v) for k, v in r.items()})
    table = Table(
        "t",
        "x.yaml",
        ("kind",),
        ((("a",), "A"),),
        (
            Col("0.5 px", "e", "%", iqr=False, take=(("noise", "0.5"),), paren="r"),
            Col("B at 0.5 px", "e", "%", iqr=False, take=(("kind", "b"), ("noise", "0.5"))),
            Col("1 px", "e", "%", iqr=False, take=(("noise", "1.0"),), paren="r"),
        ),
    )
    line = render(table, rows).splitlines()[2]
    rms = np.sqrt((1.0 + 9.0) / 2)  # √5 = 2.24, over the two runs of A at 0.5 px
    assert line == f"| A | 3 | 2.00 % ({rms:.2f}) | 30.0 % | 5.00 % |"  # one run: no RMS


def test_a_keyed_table_has_a_column_per_nuisance_from_the_sweeps_csv(tmp_path):
    """Per-nuisance metrics (JSON objects in metrics.json) reach sweep.csv as JSON and a keyed
    table: a column per key, the median of the bound's std (scaled: rad → mrad) and the RMS over
    runs of error / std, over the selected case's finished runs only."""
    import json

    from clhbvs.report.results import KeyedTable, read_rows, render
    from clhbvs.report.sweep_report import collect, write_csv

    out = tmp_path / "sw"
    jobs = []
    per_run = [  # (case, status, std of q2, ratios of f_x and q2)
        ("b", "completed", 1e-4, -1.0, 2.0),
        ("b", "completed", 3e-4, 3.0, None),
        ("b", "completed", 2e-4, 1.0, 2.0),
        ("b", "running", 9.0, 9.0, 9.0),  # unfinished: left out
        ("ml", "completed", 5.0, 5.0, 5.0),  # another case: left out
    ]
    for i, (case, status, sd, rf, rq) in enumerate(per_run):
        jid = f"j{i}"
        jobs.append({"id": jid, "overrides": {"case": case}})
        (out / "jobs" / jid).mkdir(parents=True)
        metrics = {"status": status, "theta_rel_error_final": 0.001,
                   "nuisance_bound_std": {"f_x": 0.5 + i, "q2": sd},
                   "nuisance_error_over_bound": {"f_x": rf, "q2": rq}}  # fmt: skip
        (out / "jobs" / jid / "metrics.json").write_text(json.dumps(metrics))
    (out / "sweep.json").write_text(json.dumps({"spec": {"cases": {}}, "jobs": jobs}))
    rows, axes = collect(out)
    write_csv(rows, axes, out / "sweep.csv")
    table = KeyedTable(
        "k",
        "x.yaml",
        (("case", "b"),),
        (("f_x", "f_x (px)", 1.0), ("q2", "q2 (mrad)", 1e3)),
        (("std", "nuisance_bound_std", "median"), ("ratio", "nuisance_error_over_bound", "rms")),
    )
    lines = render(table, read_rows(out / "sweep.csv")).splitlines()
    assert lines[0] == "| 3 runs | f_x (px) | q2 (mrad) |"
    rms_fx = np.sqrt((1.0 + 9.0 + 1.0) / 3)  # 1.91; q2's: √4 over its two runs with a ratio
    assert lines[2] == "| std | 1.50 | 0.200 |"  # medians of 0.5, 1.5, 2.5 and 0.1, 0.3, 0.2 mrad
    assert lines[3] == f"| ratio | {rms_fx:.2f} | 2.00 |"


def test_a_run_table_lays_out_its_cells_and_names_a_missing_one():
    from clhbvs.report.results import RunTable, render

    table = RunTable(
        "b", "configs/paper.yaml", ("seed=1",), "nuisance-bounds", 0.2, "unknown",
        (("nothing", "Nothing"), ("links", "Links")),
        (("theta", "θ", "%"), ("d34", "d34", "mm")),
    )  # fmt: skip
    cells = [("links", "theta", ""), ("nothing", "d34", "0.0001234"), ("links", "d34", "0.002"),
             ("nothing", "theta", "0.00155")]  # fmt: skip
    rows = [dict(zip(("row", "col", "value"), c)) for c in cells]
    lines = render(table, rows).splitlines()
    assert lines[:4] == [
        "| unknown | θ | d34 |",
        "|---|---|---|",
        "| Nothing | 0.155 % | 0.123 mm |",
        "| Links | — | 2.00 mm |",
    ]
    assert (
        "`clhbvs run configs/paper.yaml --set seed=1`, then `python -m clhbvs.report.bounds "
        "RUN_DIR 0.2`" in lines[5]
    )
    with pytest.raises(ValueError, match=r"b\.csv: no cell \('links', 'd34'\)"):
        render(table, [r for r in rows if (r["row"], r["col"]) != ("links", "d34")])


# the nuisance bounds are Schur complements of an ill-conditioned information: four `clhbvs
# results --runs` processes agree to the bit, but this test's process computes them up to 4.1e-8
# apart from those (measured; the same OpenBLAS kernels), 5x that is allowed
REL_OF_RUN_TABLE = {"lab-nuisance-bounds.csv": 2e-7}


def test_the_committed_run_tables_are_what_their_runs_compute(tmp_path):
    """Each run table's config, run here, and the calibrations of each calibration table's
    first M: their numbers equal the committed cells (to 1e-9, the last bits being the machine's
    BLAS), and `python -m clhbvs.report.bounds` prints the same."""
    from clhbvs.report import bounds
    from clhbvs.report.results import RESULTS_DIR, read_rows, refresh_runs

    root = tmp_path / "root"
    (root / RESULTS_DIR).mkdir(parents=True)
    shutil.copytree(ROOT / "configs", root / "configs")
    written = refresh_runs(root, tmp_path / "runs", first_row_only=True)
    assert {p.name for p in written} == {"paper-bounds.csv", "lab-nuisance-bounds.csv",
                                         "calibration-poses.csv"}  # fmt: skip
    for path in written:
        want = {(r["row"], r["col"]): r for r in read_rows(ROOT / RESULTS_DIR / path.name)}
        got = read_rows(path)
        assert len(got) >= 4, path.name  # the first M: one calibration a column
        for g in got:
            w = want[g["row"], g["col"]]
            for k in g:
                if k in ("row", "col") or (g[k] == "" and w[k] == ""):
                    continue
                rel = REL_OF_RUN_TABLE.get(path.name, 1e-9)
                assert float(g[k]) == pytest.approx(float(w[k]), rel=rel), (path.name, g, w)
    paper_run = next((tmp_path / "runs").glob("paper-*"))
    printed = bounds.bound_table(str(paper_run))[1]  # "  qe  dlt   d34 given      0–25 s 6.311 % …"
    first = read_rows(ROOT / RESULTS_DIR / "paper-bounds.csv")[0]
    assert f"0–25 s {100 * float(first['value']):.3f} %" in printed


def test_a_csv_without_a_column_its_table_reads_exits_2_naming_file_and_column(
    tmp_path, monkeypatch
):
    import csv
    import io

    root = _copy_docs(tmp_path)
    path = root / results.RESULTS_DIR / "monte-carlo.csv"
    rows = list(csv.DictReader(io.StringIO(path.read_text("utf-8"))))
    cols = [c for c in rows[0] if c != "theta_convergence_time_s"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    path.write_text(buf.getvalue(), "utf-8")
    monkeypatch.chdir(root)
    out = CliRunner().invoke(app, ["results"])
    assert out.exit_code == 2, out.output
    assert "monte-carlo.csv: no column theta_convergence_time_s" in out.output
    assert "'monte-carlo'" in out.output


def _study(seeds):
    """A ViSP calibration study's JSON with the given per-seed (ours, visp) rotation errors."""
    runs = []
    for i, (a, b) in enumerate(seeds):

        def errs(x):
            return {"rotation_error_deg": x, "translation_error_mm": 10 * x, "d34_error_mm": -x}

        runs.append(
            {
                "seed": i,
                "ours": errs(a),
                "visp": errs(b),
                "ours_minus_visp": {"rotation_deg": a - b, "translation_mm": 1.0, "d34_mm": b - a},
                "reprojection_rms_px": {"ours": 0.05, "visp": 0.1 * (i + 1)},
            }
        )
    spread = {"rotation_deg": 0.5, "translation_mm": 5.0, "d34_mm": 0.25}
    return {"runs": runs, "difference_rms": spread, "spread_ours": spread, "spread_visp": spread}


def test_the_visp_study_tables_are_laid_out_from_the_studys_json():
    from clhbvs.report.study_tables import STUDY_TABLES, render_study

    by = {t.name: t for t in STUDY_TABLES}
    data = _study([(1.0, 2.0), (2.0, 4.0), (3.0, 9.0)])
    text = render_study(by["visp-calibration"], data)
    # ours: median 2, range [1, 3]; ViSP: median 4, [2, 9]; d34 = −error: median −2 [−3, −1]
    assert (
        "| 2.00° [1.00, 3.00] | 20.0 mm [10.0, 30.0] | −2.00 mm [−3.00, −1.00] | 0.0500 px |"
        in text
    )
    assert (
        "| 4.00° [2.00, 9.00] | 40.0 mm [20.0, 90.0] | −4.00 mm [−9.00, −2.00] | 0.200 px |" in text
    )
    rms = lambda v: np.sqrt(np.mean(np.square(v)))  # noqa: E731
    assert f"| {rms([1, 2, 3]):#.3g}° / {rms([2, 4, 9]):#.3g}° |" in text  # RMS over the seeds
    diff = render_study(by["visp-calibration-difference"], data)
    assert "| median \\|difference\\| over the seeds | 2.00° | 1.00 mm | 2.00 mm |" in diff
    assert "python -m clhbvs.report.visp_study calibration --seeds 7" in diff
    det = {
        "frames": 200,
        "ours": {"detected": 200, "corner_rms_px": 0.0119, "frame_ms_median": 3.46},
        "visp": {"detected": 199, "corner_rms_px": 0.05412, "frame_ms_median": 53.2},
    }
    text = render_study(by["visp-detector"], det)
    assert (
        "| 200 / 200 | 0.0119 px | 3.5 ms |" in text and "| 199 / 200 | 0.0541 px | 53 ms" in text
    )


def test_results_studies_without_the_visp_backend_says_so_and_keeps_the_tables(monkeypatch):
    from clhbvs import visp

    monkeypatch.setattr(visp, "available", lambda: False)
    monkeypatch.chdir(ROOT)
    res = CliRunner().invoke(app, ["results", "--studies", "--check"])
    assert res.exit_code == 0, res.output
    assert "skipped the ViSP studies: they need the ViSP backend (make visp)" in res.output


def _writer(wall_ms: float, same: bool = True, kept: int = 600) -> dict:
    return {"wall_s_median": wall_ms / 1e3, "cpu_s_median": wall_ms / 1e3, "bytes": 4 * 2**20,
            "chunks": 102, "same_bytes_twice": same, "reads_back_every_message": True,
            "killed_after_half": {"messages": kept, "chunks": 51}}  # fmt: skip


def _bench(tick_us=150.0, ratio=2.3, speedup=1.9, grew=14.0):
    """A bench.json with every key the speed tables read."""
    from clhbvs.physics_floor import FLOOR, STILL

    keys = (
        "physics only", "closed loop, no logging", "closed loop + MCAP",
        "closed loop + MCAP + Rerun", "clhbvs run (set-up, loop, logs, metrics)",
        "rendered camera, no logging", "rendered camera: clhbvs run",
        "lab.yaml (every lab effect): clhbvs run",
    )  # fmt: skip
    rows = {k: {"wall_s_median": 5.0, "real_time_factor": 20.0} for k in keys}
    proc = {"wall_s_median": 6.0}
    growth = {"runs": {"100": {"wall_per_sim_s": 0.04}, "800": {"wall_per_sim_s": 0.05}}}
    law = {"runs": {"100": {"wall_per_sim_s": 0.04}, "800": {"wall_per_sim_s": 0.04}}}
    return {
        "sim_duration_s": 100.0,
        "repeats": 3,
        "machine": {"processor": "a CPU", "cpus": 2},
        "physics_us_per_step": 17.7,
        "results": rows,
        "plot_wall_s_median": 6.5,
        "logging_overhead_fraction": {"closed loop + MCAP": 0.07,
                                      "closed loop + MCAP + Rerun": 0.09},
        "live_overhead_fraction": 0.14,
        "tick": {"controller_us": 100.0, "estimator_us": tick_us - 100.0,
                 "controller_plus_estimator_us": tick_us},
        "sweep": {"jobs": 8, "job_sim_s": 100.0, "repeats": 3, "speedup_2_vs_1": speedup,
                  "workers_1": {"wall_s": 40.0}, "workers_2": {"wall_s": 40.0 / speedup}},
        "vision": {"frame_ms_median": 4.0, "corner_rms_px_noise_free": 0.01,
                   "corner_rms_px_default_noise": 0.012, "default_noise_std_gray": 2.0},
        "whole_process": {
            "processes": {"clhbvs run configs/paper.yaml": proc,
                          "clhbvs run configs/paper.yaml --no-rerun": proc,
                          FLOOR: {"wall_s_median": 6 / ratio},
                          STILL: {"wall_s_median": 5 / ratio}},
            "ratio_to_physics_floor": {"clhbvs run configs/paper.yaml": ratio,
                                       "clhbvs run configs/paper.yaml --no-rerun": ratio},
            "ratio_to_still_floor": {"clhbvs run configs/paper.yaml": 1.2 * ratio,
                                     "clhbvs run configs/paper.yaml --no-rerun": 1.2 * ratio},
            "help": {"wall_s_median": 0.22},
        },
        "peak_memory": {"100": {"peak_rss_bytes": 131 * 2**20, "log_mcap_bytes": 4 * 2**20,
                                "recording_rrd_bytes": 11 * 2**20},
                        "800": {"peak_rss_bytes": (131 + grew) * 2**20,
                                "log_mcap_bytes": 29 * 2**20,
                                "recording_rrd_bytes": 52 * 2**20}},
        "growth": {"cases": {"kind ml (information.yaml)": {**growth, "growth": 1.25},
                             "the paper's law (paper.yaml)": {**law, "growth": 1.0}}},
        "writers": {"messages": 23017, "chunks_written_before_the_kill": 51,
                    "messages_before_the_kill": 612, "repeats": 5,
                    "writers": {"python": _writer(38.0, kept=612),
                                "rust": _writer(44.0, False, 590)}},
    }  # fmt: skip


def test_the_speed_tables_judge_each_target_from_its_number():
    from clhbvs.report.bench_tables import BENCH_TABLES
    from clhbvs.report.study_tables import render_study

    by = {t.name: t for t in BENCH_TABLES}
    costs = render_study(by["bench-costs"], _bench(tick_us=150.0, speedup=1.9))
    assert "| **150 µs** | ≤ 200 µs |" in costs and "| **1.90×** | ≥ 1.8× |" in costs
    assert "| 7.0 % | ≤ 6 %: **not met** |" in costs and "| 9.0 % | ≤ 10 % |" in costs
    costs = render_study(by["bench-costs"], _bench(tick_us=250.0, speedup=1.5))
    assert "≤ 200 µs: **not met**" in costs and "≥ 1.8×: **not met**" in costs
    proc = render_study(by["bench-process"], _bench(ratio=2.3))
    assert "| 6.00 s | **2.30×** (2.76×) | ≤ 2.0×: **not met** |" in proc
    assert "replaying its logged q̇_c; nothing else) | 2.61 s | 1 | |" in proc
    assert "| `clhbvs --help` | 0.22 s | | ≤ 0.3 s |" in proc
    assert "≤ 2.0×: **not met**" not in render_study(by["bench-process"], _bench(ratio=1.9))
    memory = render_study(by["bench-memory"], _bench(grew=14.0))
    assert "| 14.0 / 25.0 MiB: grows no faster than the log |" in memory
    memory = render_study(by["bench-memory"], _bench(grew=40.0))
    assert "| 40.0 / 25.0 MiB: **faster than the log** |" in memory
    growth = render_study(by["bench-growth"], _bench())
    assert (
        "| kind ml (`information.yaml`) | 40.0 ms | 50.0 ms | **1.25** | ≤ 1.15: **not met** |"
        in growth
    )
    assert "| kind ml over the paper's law, at 800 s | | | **1.25** | ≤ 1.5 |" in growth
    assert "a CPU, 2 CPUs; medians of 3" in growth
    writers = render_study(by["bench-writers"], _bench())
    assert "after a SIGKILL at chunk 51 |" in writers
    assert "| python | 38.0 ms | 38.0 ms | 4.00 MiB | 102 | yes | yes | 612 of 612 messages |" in (
        writers
    )
    assert "| rust | 44.0 ms | 44.0 ms | 4.00 MiB | 102 | **no** | yes | 590 of 612 messages |" in (
        writers
    )


def test_results_bench_takes_a_bench_json_in_and_refuses_another_file(tmp_path, monkeypatch):
    import json

    root = tmp_path / "repo"
    shutil.copytree(ROOT / "docs", root / "docs")
    shutil.copy(ROOT / "README.md", root / "README.md")
    for d in ("configs",):
        shutil.copytree(ROOT / d, root / d)
    monkeypatch.chdir(root)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"results": {}}))
    res = CliRunner().invoke(app, ["results", "--bench", str(bad)])
    assert res.exit_code == 2 and "bad.json: not what `make bench` writes" in res.output
    assert (root / "docs/results/bench.json").read_bytes() == (
        ROOT / "docs/results/bench.json"
    ).read_bytes()
    good = tmp_path / "bench.json"
    good.write_text(json.dumps(_bench(ratio=1.5)))
    res = CliRunner().invoke(app, ["results", "--bench", str(good)])
    assert res.exit_code == 0, res.output
    assert "| **1.50×** (1.80×) | ≤ 2.0× |" in (root / "docs/performance.md").read_text()
