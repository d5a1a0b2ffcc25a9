"""Runs you can find: `clhbvs runs` lists, filters and sorts run directories by what their files
say, `compare --where` takes the same filter, and a run's tags stay out of its log."""

import json

import pytest
import yaml
from conftest import tiny_dict
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.report.index import find_runs, select

runner = CliRunner()


@pytest.fixture(scope="module")
def three_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("index")
    cfg = base / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(tiny_dict()))
    runs = base / "runs"
    for args in (
        ["--tag", "a", "--set", "seed=1", "--set", "camera.pixel_noise_std_px=0.5"],
        ["--set", "seed=2", "--set", "camera.pixel_noise_std_px=0.5"],
        ["--tag", "b", "--tag", "a", "--set", "estimator.kind=fixed"],
        ["--set", "seed=1", "--set", "camera.pixel_noise_std_px=0.5"],  # seed 1 again, untagged
    ):
        res = runner.invoke(
            app, ["run", str(cfg), "--runs-dir", str(runs), "-q", "--no-rerun", *args]
        )
        assert res.exit_code == 0, res.output
    return runs


pytestmark = pytest.mark.system


def _listed(runs, *args):
    res = runner.invoke(app, ["runs", str(runs), "--json", *args])
    assert res.exit_code == 0, res.output
    return json.loads(res.output)


def test_runs_lists_every_run_with_what_its_files_say(three_runs):
    listed = _listed(three_runs)
    assert len(listed) == 4
    for row in listed:
        d = three_runs / row["run"].split("/")[-1]
        manifest = json.loads((d / "manifest.json").read_text())
        metrics = json.loads((d / "metrics.json").read_text())
        config = yaml.safe_load((d / "config.yaml").read_text())
        assert row["status"] == manifest["status"] == "completed"
        assert row["tags"] == manifest["tags"] and row["seed"] == config["seed"]
        assert row["kind"] == config["estimator"]["kind"] and row["name"] == "tiny"
        assert row["theta_rel_error_final"] == metrics["theta_rel_error_final"]


def test_where_filters_and_sort_orders(three_runs):
    assert [r["tags"] for r in _listed(three_runs, "--where", "tag=a")] == [["a"], ["b", "a"]]
    assert [r["kind"] for r in _listed(three_runs, "--where", "kind=fixed")] == ["fixed"]
    assert {r["seed"] for r in _listed(three_runs, "--where", "seed>=1")} == {1, 2}
    assert len(_listed(three_runs, "--where", "kind=composite", "--where", "seed!=2")) == 2
    errs = [
        r["theta_rel_error_final"] for r in _listed(three_runs, "--sort", "-theta_rel_error_final")
    ]
    assert errs == sorted(errs, reverse=True)
    cut = sorted(errs)[1]
    below = _listed(three_runs, "--where", f"theta_rel_error_final<={cut!r}")
    assert sorted(r["theta_rel_error_final"] for r in below) == sorted(errs)[:2]


def test_a_key_no_run_has_exits_2_with_what_was_meant(three_runs):
    res = runner.invoke(app, ["runs", str(three_runs), "--where", "estimator.kapa=15"])
    assert res.exit_code == 2 and "'estimator.kapa': no run here has it" in res.output
    assert "did you mean estimator.kappa" in res.output
    res = runner.invoke(app, ["runs", str(three_runs), "--where", "seed~1"])
    assert res.exit_code == 2 and "KEY=VALUE" in res.output
    res = runner.invoke(app, ["runs", str(three_runs / "nope")])
    assert res.exit_code == 2 and "not a directory" in res.output


def test_a_tag_is_the_manifests_not_the_logs(three_runs):
    same_seed = _listed(three_runs, "--where", "seed=1")
    assert sorted(map(str, (r["tags"] for r in same_seed))) == ["['a']", "[]"]
    a, b = (three_runs / r["run"].split("/")[-1] / "log.mcap" for r in same_seed)
    assert a.read_bytes() == b.read_bytes()


def test_compare_takes_the_runs_a_filter_finds(three_runs, tmp_path):
    out = tmp_path / "cmp"
    res = runner.invoke(
        app,
        ["compare", "--where", "kind=composite", "--where", "seed=1", "--runs-dir",
         str(three_runs), "--out", str(out)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    rows = [line for line in (out / "compare.md").read_text().splitlines() if "tiny-" in line]
    assert len(rows) == 2
    res = runner.invoke(app, ["compare", "--where", "seed=99", "--runs-dir", str(three_runs)])
    assert res.exit_code == 2 and "no run under" in res.output


def test_a_damaged_manifest_leaves_its_run_listed_and_unknown_values_sort_last(tmp_path):
    for name, manifest, metrics in [
        ("r1", {"status": "completed", "started_utc": "2026-01-02T00:00"}, {"x": 2.0}),
        ("r2", "{not json", {"x": 1.0}),
        ("r3", {"status": "failed", "started_utc": "2026-01-01T00:00"}, {}),
    ]:
        d = tmp_path / name
        d.mkdir()
        text = manifest if isinstance(manifest, str) else json.dumps(manifest)
        (d / "manifest.json").write_text(text)
        (d / "metrics.json").write_text(json.dumps(metrics))
    entries = find_runs(tmp_path)
    assert [e.path.name for e in select(entries, [], "x")] == ["r2", "r1", "r3"]
    assert [e.path.name for e in select(entries, [], "-x")] == ["r1", "r2", "r3"]
    assert [e.path.name for e in select(entries, ["status=completed"])] == ["r1"]
    assert [e.path.name for e in select(entries, [])] == ["r3", "r1", "r2"]  # by start time


def test_runs_started_in_one_minute_list_by_their_full_start_time(tmp_path):
    # The table shows minutes; the order must not fall back to the directories' names.
    for name, started in [("a", "2026-01-01T00:00:59.5"), ("b", "2026-01-01T00:00:10.25")]:
        (tmp_path / name).mkdir()
        (tmp_path / name / "manifest.json").write_text(json.dumps({"started_utc": started}))
    entries = find_runs(tmp_path)
    assert [e.value("started") for e in entries] == ["2026-01-01 00:00"] * 2
    assert [e.path.name for e in select(entries, [])] == ["b", "a"]
    assert [e.path.name for e in select(entries, [], "-started")] == ["a", "b"]


def test_runs_whose_manifests_are_all_damaged_are_still_listed(tmp_path):
    """No start time anywhere (every manifest.json a list, a string, a number): the default
    order has nothing to sort by, which is no error; an explicit --sort by it is one."""
    for name, text in [("a", "[1, 2]"), ("b", '"str"'), ("c", "3")]:
        (tmp_path / name).mkdir()
        (tmp_path / name / "manifest.json").write_text(text)
    res = runner.invoke(app, ["runs", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    assert sorted(r["run"].split("/")[-1] for r in json.loads(res.output)) == ["a", "b", "c"]
    res = runner.invoke(app, ["runs", str(tmp_path), "--sort", "started"])
    assert res.exit_code == 2 and "'started': no run here has it" in res.output
