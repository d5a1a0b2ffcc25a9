"""A run directory made before issues 12 and 13 (commit ae52dcc, 2 s of the paper config:
tests/data/run-ae52dcc) still loads, plots, recomputes its metrics and gets comparable
baselines."""

import json
import shutil

import pytest
import yaml
from conftest import ROOT
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.report.rundata import load_run

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures

OLD = ROOT / "tests" / "data" / "run-ae52dcc"
runner = CliRunner()


def test_old_run_directory_plots_and_compares(tmp_path):
    run = tmp_path / "runs" / OLD.name
    shutil.copytree(OLD, run)
    loaded = load_run(run)
    # made before the fields existed: the behaviour it was made with
    tr = loaded.config.trajectory
    assert (tr.desired_through, tr.orientation_from, tr.reference_image) == ("truth",) * 2 + (
        "exact",
    )
    assert loaded.config.estimator.window == "at_t_e"  # was spelt `fixed`
    assert "vartheta_true" not in loaded.truth  # a field logged since
    res = runner.invoke(app, ["plot", str(run)])
    assert res.exit_code == 0, res.output
    assert "FutureWarning" not in res.output
    assert (run / "figures" / "fig4.png").is_file()
    res = runner.invoke(app, ["metrics", str(run)])
    assert res.exit_code == 0, res.output
    m = json.loads(res.output)
    assert m["theta_rel_error_vs_reference_final"] > 0  # θ̂_r from the log's set-up record
    assert m["pixel_error_true_rms_steady"] is None  # no steady window within 2 s
    assert "rotation_error_true_mean_steady" not in m  # the old log has no true R̃
    res = runner.invoke(app, ["compare", str(run)])
    assert res.exit_code == 0, res.output
    baselines = [d for d in run.parent.iterdir() if d != run]
    assert len(baselines) == 2
    for d in baselines:
        cfg = yaml.safe_load((d / "config.yaml").read_text())
        assert cfg["trajectory"]["desired_through"] == "truth"  # like the run it serves
        assert cfg["trajectory"]["reference_image"] == "exact"
