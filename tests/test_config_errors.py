"""What a config mistake is told: the path, the value given, the field meant; a sweep file given
as a config named as one; --version and --help as a newcomer reads them."""

import re
import tomllib

import pytest
from conftest import PAPER, ROOT
from typer.testing import CliRunner

from clhbvs.cli import app
from clhbvs.config_io import load_config
from clhbvs.options import ConfigError


def _error(tmp_path, text: str) -> str:
    p = tmp_path / "c.yaml"
    p.write_text(f"extends: {PAPER}\n{text}", encoding="utf-8")
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    return str(exc.value)


@pytest.mark.parametrize(
    "text, line",
    [
        (
            "estimator:\n  kapa: 3\n",
            "estimator.kapa: unknown field (not an option of estimator "
            "kind composite); did you mean estimator.kappa? (given 3)",
        ),
        ("estimater:\n  kappa: 3\n", "estimater: unknown field; did you mean estimator?"),
        ("kappa: 2\n", "kappa: unknown field; did you mean estimator.kappa? (given 2)"),
        (
            "robot:\n  tag: {size: 0.2}\n",
            "robot.tag.size: unknown field; did you mean robot.tag.size_m? (given 0.2)",
        ),
        (
            "trajectory:\n  waypoints: [{t_s: 0, position: [0.3, 0, 0.5]}]\n",
            "trajectory.waypoints.0.position: unknown field; did you mean "
            "trajectory.waypoints.0.position_m? (given [0.3, 0, 0.5])",
        ),
        (
            "estimator:\n  ml_points: qe\n",
            "estimator.ml_points: unknown field (an option of "
            "estimator kind ml, bundle, not of composite) (given 'qe')",
        ),
        ("zzz_nothing_like_it: 1\n", "zzz_nothing_like_it: unknown field (given 1)"),
        (
            "camera:\n  pixel_noise_std_px: 2e\n",
            "camera.pixel_noise_std_px: Input should be a valid number (given '2e')",
        ),
    ],
)
def test_an_unknown_or_bad_field_is_named_with_its_value_and_the_field_meant(tmp_path, text, line):
    lines = _error(tmp_path, text).splitlines()
    assert f"  {line}" in lines, lines


def test_a_number_in_quotes_is_named_as_text_with_the_yaml_1_1_trap(tmp_path):
    msg = _error(tmp_path, 'camera:\n  pixel_noise_std_px: "1e-3"\n')
    assert "(given '1e-3'): a number in quotes is text" in msg and "YAML 1.1" in msg
    # unquoted, 1e-3 is the number (as YAML 1.2 reads it), not a string as YAML 1.1 would
    p = tmp_path / "ok.yaml"
    p.write_text(f"extends: {PAPER}\ncamera:\n  pixel_noise_std_px: 1e-3\n", encoding="utf-8")
    assert load_config(p).camera.pixel_noise_std_px == 1e-3


def test_a_sweep_file_given_to_run_is_named_as_one_and_nothing_is_written(tmp_path):
    sweep = ROOT / "configs" / "sweeps" / "paper-seeds.yaml"
    res = CliRunner().invoke(app, ["run", str(sweep), "--runs-dir", str(tmp_path / "runs")])
    assert res.exit_code == 2
    assert f"{sweep} is a sweep file (it has base, grid)" in res.output
    assert f"clhbvs sweep {sweep}" in res.output and "required field" not in res.output
    assert not (tmp_path / "runs").exists()


def test_version_is_the_package_version():
    want = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    res = CliRunner().invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output == f"clhbvs {want['version']}\n"


def test_help_lists_the_commands_in_workflow_order_with_unwrapped_texts():
    names = [c.name or c.callback.__name__ for c in app.registered_commands]
    assert names[:7] == ["run", "validate", "runs", "plot", "compare", "view", "sweep"]
    for c in app.registered_commands:
        assert c.help and not re.search(r"[^\n]\n[^\n]", c.help), c.help  # no hard wraps


def test_an_os_error_names_what_failed_not_always_standard_output():
    from clhbvs.cli import os_error_line

    refused = ConnectionRefusedError(111, "Connection refused")  # Ray's, a socket's: no file
    assert os_error_line(refused) == "error: ConnectionRefusedError: Connection refused"
    full = OSError(28, "No space left on device", "runs/x/figures/fig4.png")
    assert os_error_line(full) == "error: runs/x/figures/fig4.png: No space left on device"
    import io

    import typer

    class Full(io.StringIO):
        def write(self, s):
            raise OSError(28, "No space left on device")

    for err, stream in ((False, "standard output"), (True, "standard error")):
        with pytest.raises(OSError) as exc:
            typer.echo("the run directory", file=Full(), err=err)  # as a command prints
        assert (
            os_error_line(exc.value) == f"error: cannot write to {stream}: No space left on device"
        )
