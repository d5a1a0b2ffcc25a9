import copy

import pytest
import yaml
from conftest import PAPER, ROOT, paper_dict

from clhbvs.config import ConfigError
from clhbvs.config_io import apply_override, build_config, load_config
from clhbvs.setup import build_setup


def load_with(tmp_path, text: str):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return load_config(p)


def test_paper_config_loads_and_matches_section_iv():
    cfg = load_config(PAPER)
    assert cfg.camera.K == [[608, 0, 327], [0, 608, 232], [0, 0, 1]]
    assert (cfg.camera.width_px, cfg.camera.height_px, cfg.camera.fps) == (640, 480, 30)
    assert cfg.controller.Kp == [4e-5, 4e-5, 0.2] and cfg.controller.Komega == [0.2] * 3
    e = cfg.estimator
    assert (e.gamma, e.kappa, e.rho, e.t_e_s, e.tau_d_s) == (0.4, 15, 3, 25, 25)
    assert [w.t_s for w in cfg.trajectory.waypoints] == [0, 30, 60, 100]
    assert cfg.substeps * cfg.camera.fps == cfg.physics_hz


def test_overrides_parse_values_as_yaml():
    cfg = load_config(
        PAPER,
        [
            "estimator.kappa=0",
            "seed=3",
            "estimator.d34=truth",
            "camera.position_m=[1.9, 0.1, 0.7]",
            "estimator.theta0.3=0.5",
        ],
    )
    assert cfg.estimator.kappa == 0 and cfg.seed == 3 and cfg.estimator.d34 == "truth"
    assert cfg.camera.position_m == [1.9, 0.1, 0.7] and cfg.estimator.theta0[3] == 0.5
    assert load_config(PAPER, ["estimator.d34=1.9"]).estimator.d34 == 1.9


def test_an_exponent_without_a_dot_is_a_number():
    """1e-4 is a float (YAML 1.2, and what a user means), not YAML 1.1's string; quoted, a
    string; integers stay integers."""
    from clhbvs.config_io import parse_yaml

    data = parse_yaml("a: 1e-4\nb: -2E+3\nc: 12\nd: '1e-4'\ne: 1.0e-4\nf: '1_0e1'", "x")
    assert data == {"a": 1e-4, "b": -2000.0, "c": 12, "d": "1e-4", "e": 1e-4, "f": "1_0e1"}
    assert type(data["c"]) is int
    with pytest.raises(ConfigError, match="only in YAML 1.1"):  # YAML 1.2 and JSON: a string
        parse_yaml("f: 1_0e1", "x")
    cfg = load_config(PAPER, ["robot.joint_noise_std_rad=1e-4"])
    assert cfg.robot.joint_noise_std_rad == 1e-4


@pytest.mark.parametrize(
    "override, needle",
    [
        ("estimator.kapa=1", "estimator.kapa: unknown field"),
        ("estimator.theta0=[1, 2, 3]", "estimator.theta0"),
        ("estimator.d34=true", "estimator.d34"),
        ("estimator.d34=yes", "estimator.d34"),
        ("duration_s=-1", "duration_s"),
        ("duration_s=0", "duration_s"),
        ("duration_s=.nan", "duration_s"),
        ("camera.fps=.inf", "camera.fps"),
        ("estimator.gamma=-1e-3", "estimator.gamma"),  # a number (YAML 1.2), not positive
        ("camera.pixel_noise_std_px=on", "camera.pixel_noise_std_px"),
        ("physics_hz=1000", "physics_hz"),
        ("controller.Kp=[1, 0, 1]", "controller.Kp"),
        ("estimator.kind=magic", "estimator.kind"),
        ("camera.K=[[1, 0, 0], [0, 1, 0]]", "camera.K"),
        ("seed=1.5", "seed"),
    ],
)
def test_bad_values_name_the_field(override, needle):
    with pytest.raises(ConfigError) as exc:
        load_config(PAPER, [override])
    assert needle in str(exc.value)


def test_missing_field_and_missing_file(tmp_path):
    d = paper_dict()
    del d["estimator"]["theta0"]
    with pytest.raises(ConfigError, match="estimator.theta0: required field is missing"):
        build_config(d, "x.yaml")
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="a directory, not a config file"):
        load_config(tmp_path)
    with pytest.raises(ConfigError, match="camera.sensor.blur_sigma_px.*less than or equal to 50"):
        load_config(ROOT / "configs" / "paper.yaml", ["camera.sensor.blur_sigma_px=1000"])
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_with(tmp_path, "name: [unclosed")
    with pytest.raises(ConfigError, match="duplicate key"):
        load_with(tmp_path, "name: a\nname: b\n")


def test_bad_override_syntax():
    with pytest.raises(ConfigError, match="dotted.path=value"):
        apply_override({}, "estimator.kappa")
    with pytest.raises(ConfigError, match="not a section"):
        apply_override({"seed": 1}, "seed.x=2")
    q0 = {"robot": {"q0": [0.0] * 7}}
    for bad in ("robot.q0.9=1", "robot.q0.x=1", "robot.q0.9.a=1"):  # not "is not a section"
        with pytest.raises(
            ConfigError, match=r"robot.q0 is a list of 7; '(9|x)' is not an index 0–6"
        ):
            apply_override(q0, bad)
    assert apply_override(q0, "robot.q0.6=0.5")["robot"]["q0"][6] == 0.5


def test_setup_rejects_tag_out_of_view_and_bad_q0():
    d = paper_dict()
    d["camera"]["look_at_m"] = [0.3, 1.5, 0.7]  # camera looks away from the robot
    with pytest.raises(ConfigError, match="not inside the image|leaves the image|not in view"):
        build_setup(build_config(d, "x"))
    d = paper_dict()
    d["robot"]["q0"] = [-0.2, -0.89, -0.02, -2.31, 0.07, 1.51, 2.4]
    with pytest.raises(ConfigError, match="robot.q0: the tag is not in view"):
        build_setup(build_config(d, "x"))
    d = paper_dict()
    d["robot"]["q0"][3] = 0.5
    with pytest.raises(ConfigError, match=r"robot.q0.3: .* outside the joint limits"):
        build_setup(build_config(d, "x"))


def test_d34_choices():
    base = paper_dict()
    s_ref = build_setup(build_config(base, "x"))
    assert s_ref.lab.d34 == pytest.approx(s_ref.lab.D_ref[2, 3])
    d = copy.deepcopy(base)
    d["estimator"].update(d34="truth", d34_scale=1.05)
    s = build_setup(build_config(d, "x"))
    assert s.lab.d34 == pytest.approx(1.05 * s.world.D[2, 3])
    assert abs(s_ref.lab.D_ref[2, 3] - s_ref.world.D[2, 3]) <= 0.02 + 1e-12  # translation_error_m


def test_config_roundtrip_yaml():
    from clhbvs.config_io import config_to_yaml

    cfg = load_config(PAPER)
    assert build_config(yaml.safe_load(config_to_yaml(cfg)), "x") == cfg


def test_window_fixed_is_a_deprecated_alias_of_at_t_e():
    from conftest import paper_dict

    d = paper_dict()
    d["estimator"]["window"] = "fixed"
    with pytest.warns(FutureWarning, match="at_t_e"):
        cfg = build_config(d, "x")
    assert cfg.estimator.window == "at_t_e"


def test_kinds_and_models_come_from_their_registries():
    from conftest import paper_dict

    from clhbvs.cameras import CAMERA_MODELS
    from clhbvs.estimators import ESTIMATORS

    schema = build_config(paper_dict(), "x").model_json_schema()
    kinds = list(schema["properties"]["estimator"]["discriminator"]["mapping"])
    models = schema["$defs"]["CameraConfig"]["properties"]["model"]["enum"]
    assert sorted(kinds) == sorted(ESTIMATORS) and models == list(CAMERA_MODELS)
    d = paper_dict()
    d["estimator"]["kind"] = "kalman"
    with pytest.raises(ConfigError, match="estimator.kind"):
        build_config(d, "x")


def test_cli_choices_refuse_bad_values_with_exit_2(tiny_config_file):
    from typer.testing import CliRunner

    from clhbvs.calibration.solve import METHODS
    from clhbvs.cli import app
    from clhbvs.cli.calibrate import HandEyeMethod

    assert {m.value for m in HandEyeMethod} == set(METHODS)
    res = CliRunner().invoke(app, ["run", str(tiny_config_file), "--progress", "fancy"])
    assert res.exit_code == 2 and "--progress" in res.output


def test_a_config_states_its_difference_from_another(tmp_path):
    """extends: the base's fields merged in (mappings key by key, lists replaced), the
    extending file's win; chains; a kind switched by the child drops the base kind's options;
    loops and missing bases are named errors."""
    base = paper_dict()
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    child = {
        "extends": "base.yaml",
        "name": "child",
        "camera": {"pixel_noise_std_px": 0.5},
        "trajectory": {"waypoints": base["trajectory"]["waypoints"][:2]},
    }
    (tmp_path / "child.yaml").write_text(yaml.safe_dump(child))
    grand = {"extends": "child.yaml", "estimator": {"kind": "fixed"}}
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "grand.yaml").write_text(
        yaml.safe_dump({**grand, "extends": "../child.yaml"})
    )
    cfg = load_config(tmp_path / "child.yaml")
    ref = build_config(base, "x")
    assert cfg.name == "child" and cfg.camera.pixel_noise_std_px == 0.5
    assert cfg.camera.position_m == ref.camera.position_m  # merged key by key
    assert len(cfg.trajectory.waypoints) == 2  # a list is replaced
    g = load_config(tmp_path / "sub" / "grand.yaml")  # relative to the extending file
    assert g.estimator.kind == "fixed" and g.name == "child" and not hasattr(g.estimator, "kappa")
    (tmp_path / "a.yaml").write_text("extends: b.yaml\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\n")
    with pytest.raises(ConfigError, match="extends: a loop"):
        load_config(tmp_path / "a.yaml")
    (tmp_path / "c.yaml").write_text("extends: nowhere.yaml\nname: c\n")
    with pytest.raises(ConfigError, match=r"c.yaml: extends: .*nowhere.yaml not found"):
        load_config(tmp_path / "c.yaml")


def test_shipped_configs_are_differences_that_resolve_as_stated():
    """Every shipped experiment but paper.yaml extends another; what it resolves to is what the
    run directory keeps (the resolved config has no extends, and loads alone)."""
    from clhbvs.config_io import config_to_yaml

    for path in sorted((ROOT / "configs").glob("*.yaml")):
        text = yaml.safe_load(path.read_text())
        assert ("extends" in text) == (path.name != "paper.yaml"), path.name
        cfg = load_config(path)
        again = build_config(yaml.safe_load(config_to_yaml(cfg)), "resolved")
        assert again == cfg
