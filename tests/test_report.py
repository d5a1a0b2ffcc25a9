"""clhbvs plot / compare on a real short run: files, Table I, data provenance, refusals."""

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import tiny_dict
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.recording.mcap_log import read_log
from clhbvs.report.figures import (
    FIG4_PANELS,
    MIN_FONT_PT,
    OTHER_FIGURES,
    STYLE,
    TASKS,
    WIDTHS_IN,
    draw_figure,
    panel_depths,
    panel_pixels,
)
from clhbvs.report.rundata import load_run
from clhbvs.report.table1 import PAPER_TABLE1

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures

runner = CliRunner()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    base = tmp_path_factory.mktemp("rep")
    d = tiny_dict()
    d["duration_s"] = 32.0  # reaches the first Table I instant (31 s)
    d["trajectory"]["waypoints"].append({"t_s": 20.0, "position_m": [0.36, -0.12, 0.5]})
    cfg = base / "r.yaml"
    cfg.write_text(yaml.safe_dump(d))
    res = runner.invoke(app, ["run", str(cfg), "--runs-dir", str(base / "runs"), "--quiet"])
    assert res.exit_code == 0, res.output
    return base / "runs" / res.output.strip().splitlines()[-1].split("/")[-1]


def test_plot_writes_every_file_and_table1_matches_metrics(run_dir):
    res = runner.invoke(app, ["plot", str(run_dir), "--workers", "1"])
    assert res.exit_code == 0, res.output
    out = run_dir / "figures"
    stems = ["fig4", *(s for s, _ in FIG4_PANELS), *OTHER_FIGURES]
    # a line a figure as it is drawn, k of n, on stderr (CliRunner mixes it in)
    told = [line.split()[1] for line in res.output.splitlines() if line.startswith("[")]
    assert told == stems and f"[{len(stems)}/{len(stems)}] " in res.output
    for stem in stems:
        for ext in ("png", "pdf"):
            f = out / f"{stem}.{ext}"
            assert f.is_file() and f.stat().st_size > 5000, f
    metrics = json.loads((run_dir / "metrics.json").read_text())
    rows = list(csv.DictReader((out / "table1.csv").open()))
    assert len(rows) == len(metrics["table1"]) == 1
    for row, m in zip(rows, metrics["table1"]):
        for k in ("t_s", "z_hat_m", "z_m", "z_d_m", "theta_rel_error_pct"):
            assert float(row[k]) == pytest.approx(m[k], rel=1e-12)
        assert float(row["paper_z_m"]) == PAPER_TABLE1[31][1]
    md = (out / "table1.md").read_text()
    assert f"{metrics['table1'][0]['z_m']:.3f}" in md and "4.88" in md
    assert r"\begin{tabular}" in (out / "table1.tex").read_text()


def test_plotted_series_are_the_logged_values(run_dir):
    """The lines drawn are exactly the series decoded from log.mcap."""
    import matplotlib.pyplot as plt

    log = read_log(run_dir / "log.mcap")
    run = load_run(run_dir)
    fig, ax = plt.subplots()
    panel_pixels(ax, run)
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert np.array_equal(lines["$u$"].get_ydata(), log["/clhbvs/tick"]["p"][:, 0])
    assert np.array_equal(lines["$v_d$"].get_ydata(), log["/clhbvs/tick"]["p_d"][:, 1])
    ax.clear()
    panel_depths(ax, run)
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert np.array_equal(lines["$z$"].get_ydata(), log["/clhbvs/ground_truth"]["z"])
    assert np.array_equal(lines[r"$\hat z$"].get_ydata(), log["/clhbvs/tick"]["z_hat"])
    plt.close(fig)


@pytest.mark.parametrize("size", ["column", "page"])
def test_figures_are_print_ready(run_dir, size):
    """At the IEEE width, every text ≥ 8 pt, no legend over any axes' data area, and no run id
    on the figure (it is in the files' metadata: test_plot_…)."""
    import matplotlib.pyplot as plt

    run = load_run(run_dir)
    with plt.rc_context(STYLE):
        for task in TASKS:
            fig = draw_figure(task, run, size)
            w, _ = fig.get_size_inches()
            assert w == pytest.approx(WIDTHS_IN["page" if task == "fig4" else size]), task
            fig.canvas.draw()
            r = fig.canvas.get_renderer()
            texts = [t for t in fig.findobj(plt.Text) if t.get_visible() and t.get_text()]
            assert texts and min(t.get_fontsize() for t in texts) >= MIN_FONT_PT, task
            assert not any(run_dir.name in t.get_text() for t in texts), task
            legends = [a.get_legend() for a in fig.axes if a.get_legend()] + fig.legends
            if task == "fig4":
                assert len(legends) == 6  # (c) and (d) have one line each
            for leg in legends:
                box = leg.get_window_extent(r)
                for ax in fig.axes:
                    if ax.name != "3d":  # a 3-D axes' box is its whole cell
                        assert not box.overlaps(ax.get_window_extent(r)), (task, ax.get_title())
            plt.close(fig)


def test_figure_files_have_the_print_size_and_the_run_in_their_metadata(run_dir, tmp_path):
    import re

    from PIL import Image

    res = runner.invoke(app, ["plot", str(run_dir), "--size", "column", "--workers", "1"])
    assert res.exit_code == 0, res.output
    out = run_dir / "figures"
    pdf = (out / "fig5_prediction_error.pdf").read_bytes()
    ((w, h),) = {
        tuple(map(float, m)) for m in re.findall(rb"/MediaBox \[ 0 0 ([\d.]+) ([\d.]+) \]", pdf)
    }
    assert w == pytest.approx(3.5 * 72, abs=0.01)  # points
    assert f"clhbvs run {run_dir.name}".encode() in pdf
    png = Image.open(out / "fig4.png")
    assert png.size[0] == round(7.16 * 300)  # Fig. 4 is page-wide at 300 dpi
    assert run_dir.name in png.info["Description"]
    res = runner.invoke(app, ["plot", str(run_dir), "--size", "poster"])
    assert res.exit_code == 2 and "poster" in res.output


def test_reading_some_fields_gives_the_same_arrays(run_dir):
    only = {"/clhbvs/tick": ["t", "theta_hat"], "/clhbvs/ground_truth": ["theta"]}
    full, part = read_log(run_dir / "log.mcap"), read_log(run_dir / "log.mcap", only)
    assert {t: sorted(f) for t, f in part.items()} == {t: sorted(f) for t, f in only.items()}
    for topic, fields in only.items():
        for f in fields:
            assert np.array_equal(part[topic][f], full[topic][f])
    assert len(part["/clhbvs/tick"]["t"]) > 10 and np.all(np.diff(part["/clhbvs/tick"]["t"]) > 0)


def test_compare_one_run_runs_then_reuses_baselines(run_dir, tmp_path):
    out = tmp_path / "cmp"
    res = runner.invoke(app, ["compare", str(run_dir), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "ran fixed baseline" in res.output and "ran gradient baseline" in res.output
    assert f"fixed baseline: looking for one beside {run_dir}" in res.output  # before it runs
    # the gradient baseline runs with its own gain (the registry's), not CL-HBVS's γ
    grad = Path(res.output.split("ran gradient baseline: ")[1].split()[0])
    assert yaml.safe_load((grad / "config.yaml").read_text())["estimator"]["gamma"] == 50.0
    assert "estimator.gamma=50.0" in json.loads((grad / "manifest.json").read_text())["overrides"]
    for f in ("compare.md", "compare.csv", "compare.png", "compare.pdf"):
        assert (out / f).is_file()
    rows = list(csv.DictReader((out / "compare.csv").open()))
    assert [r["method"] for r in rows] == [
        "CL-HBVS",
        "calibrated (ViSP-style)",
        "adaptive HBVS (gradient)",
    ]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert float(rows[0]["theta_rel_error_final"]) == pytest.approx(
        metrics["theta_rel_error_final"]
    )
    # the composite law learns, the gradient law does not
    assert float(rows[0]["theta_rel_error_final"]) < 0.1 * float(rows[2]["theta_rel_error_final"])
    res = runner.invoke(app, ["compare", str(run_dir), "--out", str(out)])
    assert res.exit_code == 0 and "reusing fixed baseline" in res.output
    # a baseline made by other code (another commit) is not reused
    fixed = Path(res.output.split("reusing fixed baseline: ")[1].split()[0])
    man = json.loads((fixed / "manifest.json").read_text())
    man["git"]["commit"] = "0" * 40
    (fixed / "manifest.json").write_text(json.dumps(man))
    res = runner.invoke(app, ["compare", str(run_dir), "--out", str(out)])
    assert res.exit_code == 0 and "ran fixed baseline" in res.output
    assert "reusing gradient baseline" in res.output


def test_compare_refuses_missing_and_mismatched(run_dir, tmp_path):
    res = runner.invoke(app, ["compare", str(run_dir), str(tmp_path / "nope")])
    assert res.exit_code == 2 and "no such run directory" in res.output
    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken)
    (broken / "log.mcap").unlink()
    res = runner.invoke(app, ["compare", str(run_dir), str(broken)])
    assert res.exit_code == 2 and "log.mcap: missing" in res.output
    other = tmp_path / "other"
    shutil.copytree(run_dir, other)
    cfg = yaml.safe_load((other / "config.yaml").read_text())
    cfg["duration_s"] = 31.0
    (other / "config.yaml").write_text(yaml.safe_dump(cfg))
    res = runner.invoke(app, ["compare", str(run_dir), str(other)])
    assert (
        res.exit_code == 2 and "not runs of the same experiment (duration_s differs)" in res.output
    )
    res = runner.invoke(app, ["plot", str(tmp_path / "nope")])
    assert res.exit_code == 2 and "no such run directory" in res.output


def test_plot_starts_no_more_workers_than_figures_or_cores(monkeypatch, tmp_path):
    """`plot --workers 40`: the pool is sized min(40, figures, cores), not 40 processes."""
    import concurrent.futures
    import os

    from clhbvs.report.figures import TASKS, write_figures

    sizes = []

    class Refused(Exception):
        pass

    def pool(workers, *args, **kwargs):
        sizes.append(workers)
        raise Refused

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", pool)
    monkeypatch.setattr(os, "cpu_count", lambda: 64)
    with pytest.raises(Refused):
        write_figures(None, tmp_path, workers=40)  # type: ignore[arg-type]
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    with pytest.raises(Refused):
        write_figures(None, tmp_path, workers=40)  # type: ignore[arg-type]
    assert sizes == [min(40, len(TASKS)), 2]


def test_no_titles_leaves_the_figures_titles_off_and_in_their_metadata(run_dir, tmp_path):
    from PIL import Image

    from clhbvs.report.figures import drop_titles, plt

    run = load_run(run_dir)
    with plt.rc_context(STYLE):
        for task, want in [("fig3_path", "Fig. 3: "), ("fig5_prediction_error", "Fig. 5: ")]:
            fig = draw_figure(task, run)
            assert drop_titles(fig).startswith(want)
            texts = [fig.get_suptitle(), *(ax.get_title() for ax in fig.axes)]
            assert not any(s.startswith("Fig.") for s in texts), texts
            plt.close(fig)
        fig = draw_figure("fig4", run)
        drop_titles(fig)
        assert fig.axes[0].get_title().startswith("(a)")  # panel labels stay
        plt.close(fig)
    res = runner.invoke(app, ["plot", str(run_dir), "--no-titles", "--workers", "1"])
    assert res.exit_code == 0, res.output
    with Image.open(run_dir / "figures" / "fig3_path.png") as im:
        assert im.text["Title"].startswith("Fig. 3: desired and actual path")


def test_fig3_shows_how_far_the_path_is_from_the_desired_one(run_dir):
    """The panel under the 3-D path draws 1e3‖x − x_d‖ of the log's ground truth (mm)."""
    from clhbvs.report.figures import plt

    log = read_log(run_dir / "log.mcap")["/clhbvs/ground_truth"]
    want = 1e3 * np.linalg.norm(log["x_base"] - log["x_d_base"], axis=1)
    with plt.rc_context(STYLE):
        fig = draw_figure("fig3_path", load_run(run_dir))
        panel = next(ax for ax in fig.axes if ax.name != "3d")
        drawn = np.concatenate([line.get_ydata() for line in panel.get_lines()])
        plt.close(fig)
    assert len(drawn) >= len(want)  # sub-tasks share their boundary samples
    assert np.isin(want, drawn).all() and np.isin(drawn, want).all()


def test_compare_averages_the_noisy_traces_over_one_second():
    from clhbvs.report.compare import running_mean

    t = np.arange(0, 3, 0.25)  # 4 samples a second
    y = np.arange(len(t), dtype=float)
    m = running_mean(t, y)
    assert m[0] == 0 and m[1] == 0.5 and m[3] == 1.5  # fewer samples at the start
    assert np.array_equal(m[3:], [np.mean(y[k - 3 : k + 1]) for k in range(3, len(y))])


def test_figure_workers_get_the_run_from_memory_not_through_the_pipe(run_dir, tmp_path):
    """The run is never pickled to the figure workers (3 MB a figure through the pool's pipe
    once blocked its feeder thread at a stop): a run that refuses pickling still draws, and
    every figure equals the one drawn in this process."""
    from clhbvs.report.figures import write_figures

    class Unpicklable(type(load_run(run_dir))):
        def __reduce_ex__(self, protocol):
            raise AssertionError("the run was pickled")

    run = load_run(run_dir)
    object.__setattr__(run, "__class__", Unpicklable)
    pooled = write_figures(run, tmp_path / "pooled", workers=2)
    serial = write_figures(run, tmp_path / "serial", workers=1)
    assert [p.name for p in pooled] == [p.name for p in serial] and len(pooled) == 2 * len(TASKS)
    for a, b in zip(pooled, serial):
        if a.suffix == ".png":
            assert a.read_bytes() == b.read_bytes(), a.name


def test_fig3_numbers_each_waypoint_beside_its_point_not_on_it(run_dir):
    """Column and page width: one label a waypoint (1…4), drawn beside the waypoint's marker
    (its box clear of the marker's centre, ≥ 5 px away horizontally) and inside the figure."""
    from mpl_toolkits.mplot3d import proj3d

    from clhbvs.report.figures import plt

    run = load_run(run_dir)
    n = sum(1 for w in run.config.trajectory.waypoints if w.t_s <= run.t[-1] + 1.0)
    with plt.rc_context(STYLE):
        for size in ("column", "page"):
            fig = draw_figure("fig3_path", run, size)
            fig.canvas.draw()
            renderer = fig.canvas.get_renderer()
            ax = next(a for a in fig.axes if a.name == "3d")
            labels = [t for t in ax.texts if t.get_text().isdigit()]
            assert sorted(t.get_text() for t in labels) == [str(i + 1) for i in range(n)]
            marks = [c for c in ax.collections if len(c.get_offsets()) == 1]  # the waypoints
            centres = [ax.transData.transform(c.get_offsets()[0]) for c in marks]  # as drawn
            assert len(centres) == n
            for t in labels:
                x, y, z = t._x, t._y, t.get_position_3d()[2]
                u, v, _ = proj3d.proj_transform(x, y, z, ax.get_proj())
                anchor = ax.transData.transform((u, v))
                mark = min(centres, key=lambda c: np.hypot(*(c - anchor)))
                assert np.hypot(*(mark - anchor)) < 1.0  # the label belongs to this marker
                t.set_position((u, v))  # where draw() puts it
                box = t.get_window_extent(renderer)
                assert fig.bbox.contains(box.x0, box.y0) and fig.bbox.contains(box.x1, box.y1)
                assert not box.contains(*mark), (size, t.get_text())
                assert min(abs(box.x0 - mark[0]), abs(box.x1 - mark[0])) >= 5.0
            plt.close(fig)
