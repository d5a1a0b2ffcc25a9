"""The designed excitation keeps every limit it claims, checked independently of the design's
own checks (finite differences, projection, IK at a finer rate), and lowers the bound."""

import numpy as np
import pytest
from conftest import PAPER, paper_dict
from typer.testing import CliRunner

from clhbvs._pybullet import pb
from clhbvs.camera import project
from clhbvs.cli import app
from clhbvs.config_io import build_config
from clhbvs.design import Limits, _excitation, _trajectory, design_excitation
from clhbvs.franka import MAX_VEL
from clhbvs.information import PAPER_DATA, theta_crlb_rel
from clhbvs.robot import REACH_TOL, Panda, solve_ik
from clhbvs.setup import build_setup

pytestmark = pytest.mark.system  # end to end: closed-loop runs, subprocesses, sweeps, figures


@pytest.fixture(scope="module")
def designed():
    cfg = build_config(paper_dict(), "design-test")
    S = build_setup(cfg)
    lim = Limits(check_noise_px=(1.0,), check_seeds=(0,))  # one closed-loop check: CI time
    return cfg, S, design_excitation(cfg, S.lab, PAPER_DATA, lim, iterations=4, seed=1)


def test_design_respects_its_limits(designed):
    cfg, S, d = designed
    lim, e = Limits(), d.excitation
    x = np.r_[e.position_amplitude_m, e.rotation_amplitude_deg, e.frequency_hz]
    traj = _trajectory(S.lab, [_excitation(x, e.until_s)])
    dt = 1.0 / 30
    ts = np.arange(0.0, e.until_s, dt)
    poses = [traj.sample(float(t)) for t in ts]
    P = np.array([s.p for s in poses])
    speed = np.linalg.norm(np.diff(P, axis=0), axis=1) / dt  # finite differences, not s.v
    assert speed.max() <= lim.max_speed_m_s * 1.01
    for s in poses:
        pix, z = project(S.lab.K, S.lab.D_ref, s.p + S.lab.P_tag @ s.R.T)
        assert np.all(z > 0)
        assert np.all(pix > lim.margin_px) and np.all(
            pix < [640 - lim.margin_px, 480 - lim.margin_px]
        )
    client = pb.connect(pb.DIRECT)  # the robot at 4 Hz over the window
    try:
        robot = Panda(client, 1.0 / cfg.physics_hz, S.lab.T_hand_tag)
        q, qs = np.array(cfg.robot.q0, float), []
        for t in np.arange(0.0, e.until_s, 0.25):
            s = traj.sample(float(t))
            q, err = solve_ik(robot, s.p, s.R, q)
            assert err <= REACH_TOL, t
            m = lim.joint_margin_rad - 0.05  # IK from another chain of starts: ≈ 0.05 rad apart
            assert np.all(q[:7] >= robot.q_lower + m) and np.all(q[:7] <= robot.q_upper - m)
            assert q[3] <= robot.q_upper[3] - (lim.elbow_margin_rad - 0.05)
            qs.append(q[:7].copy())
    finally:
        pb.disconnect(client)
    qd = np.abs(np.diff(qs, axis=0)) / 0.25
    assert np.all(qd <= lim.joint_limit_fraction * np.array(MAX_VEL))


def test_design_lowers_the_predicted_bound(designed):
    """Recomputed at the camera's 30 Hz over [0, T_e): the designed motion's bound is the one
    reported and lower than the config's own excitation's."""
    cfg, S, d = designed
    e = d.excitation
    x = np.r_[e.position_amplitude_m, e.rotation_amplitude_deg, e.frequency_hz]

    def bound(traj):
        P = np.array([traj.sample(float(t)).p for t in np.arange(0.0, 25.0, 1 / 30)])
        return theta_crlb_rel(S.lab.K, S.lab.D_ref, P, 1.0, PAPER_DATA)

    before, after = bound(S.lab.trajectory), bound(_trajectory(S.lab, [_excitation(x, 25.0)]))
    reported = d.crlb["CL-HBVS"]  # the paper's law's data (Q_e in the window, d34 given)
    assert before == pytest.approx(reported[0], rel=0.05)  # the design samples at 10 Hz
    assert after == pytest.approx(reported[1], rel=0.05)
    assert after < 0.6 * before


def test_kind_mls_reported_bound_is_that_of_the_whole_run(designed):
    """--span data (the default): kind ml learns from every measured tick, so its reported
    bound is that of the four corners over the whole run (0–100 s, recomputed at 30 Hz), not
    of the window's."""
    from clhbvs.information import DataModel

    cfg, S, d = designed
    e, lab = d.excitation, S.lab
    x = np.r_[e.position_amplitude_m, e.rotation_amplitude_deg, e.frequency_hz]
    data = DataModel("tag", "all", "rigid", False)

    def bound(traj, until_s):
        samples = [traj.sample(float(t)) for t in np.arange(0.0, until_s, 1 / 30)]
        P = np.concatenate([s.p + lab.P_tag @ s.R.T for s in samples])
        return theta_crlb_rel(lab.K, lab.D_ref, P, 1.0, data)

    designed_traj = _trajectory(lab, [_excitation(x, 25.0)])
    reported = d.crlb["CL-HBVS, ML pose"]
    assert reported[0] == pytest.approx(bound(lab.trajectory, cfg.duration_s), rel=0.05)
    assert reported[1] == pytest.approx(bound(designed_traj, cfg.duration_s), rel=0.05)
    assert reported[1] < 0.9 * bound(designed_traj, 25.0)  # more than the window's data


def test_design_refuses_an_unknown_span(tmp_path):
    out = tmp_path / "d.yaml"
    res = CliRunner().invoke(app, ["design", str(PAPER), "--out", str(out), "--span", "all"])
    assert res.exit_code == 2 and "--span 'all': not data or window" in res.output
    assert not out.exists()


@pytest.mark.parametrize("levels", ["a,1", "-1", "1e9"])
def test_design_refuses_bad_check_levels(tmp_path, levels):
    out = tmp_path / "d.yaml"
    res = CliRunner().invoke(
        app, ["design", str(PAPER), "--out", str(out), "--check-noise", levels]
    )
    assert res.exit_code == 2 and "--check-noise" in res.output and not out.exists()


def test_design_refuses_a_window_too_short_for_any_bound(tmp_path):
    """25 (smaller): `design` with a tiny T_e raised "Singular matrix" (later: searched, then
    exit 1). The config's own excitation has no finite bound there: exit 2 at once, the field
    named, nothing written."""
    out = tmp_path / "d.yaml"
    args = ["design", str(PAPER), "--out", str(out), "--set", "estimator.t_e_s=0.05"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "estimator.t_e_s: 0.05 s leaves the design 1 pose(s)" in res.output
    assert "generation" not in res.output and not out.exists()


def test_design_progress_says_how_long_at_most_is_left(monkeypatch, capsys):
    import time

    from clhbvs.cli.design import _progress

    clock = iter([100.0, 110.0, 130.0])
    monkeypatch.setattr(time, "perf_counter", lambda: next(clock))
    progress = _progress(False)  # started at 100 s
    progress(2, 10, 0.0123)  # 10 s for 2 generations: 8 more take at most 40 s
    progress(10, 10, 0.01)
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "  generation 2/10: predicted CRLB at 1 px 1.23 % (10 s, ≤ 40 s left)",
        "  generation 10/10: predicted CRLB at 1 px 1 % (30 s, ≤ 0 s left)",
    ]


def test_a_config_path_with_a_newline_stays_one_comment_line(designed):
    """The designed config names its source in a comment: a path holding a newline broke it
    (the rest of the path became YAML, a traceback after all the work)."""
    import yaml

    from clhbvs.design import designed_config

    cfg, S, d = designed
    _, text = designed_config(cfg, "/tmp/a\nb\t.yaml", "composite", d, Limits())
    assert "# /tmp/a\\nb\\t.yaml with the learning-window" in text
    assert build_config(yaml.safe_load(text), "x").trajectory.excitation == d.excitation
