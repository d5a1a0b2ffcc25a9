"""The arm and the tag as built: link errors in the simulated arm's URDF, the tag's size and mount
errors — drawn per run, seen by the world, never by the lab's models."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import tiny_dict

from clhbvs._pybullet import pb
from clhbvs.arm_model import _chain, _rotation
from clhbvs.calibration.procedure import collect
from clhbvs.config_io import build_config
from clhbvs.robot import Panda, tag_mount
from clhbvs.setup import build_setup, build_world
from clhbvs.urdf import N_LINKS, chain_joint_names, panda_urdf

Q = np.array([-0.2048, -0.8899, -0.0216, -2.3135, 0.066, 1.5088, 0.3655])


def _fk(errors: np.ndarray, q: np.ndarray, T_hand_tag: np.ndarray) -> np.ndarray:
    """T_base_tag by composing the nominal file's joint origins, each moved by its error."""
    T, i = np.eye(4), 0
    for (T_joint, axis, _, _), d in zip(_chain(), errors, strict=True):
        T_moved = T_joint.copy()
        T_moved[:3, 3] += d
        T = T @ T_moved
        if axis is not None:
            R = np.eye(4)
            R[:3, :3] = _rotation(axis, float(q[i]))
            T, i = T @ R, i + 1
    return T @ T_hand_tag


def test_the_chain_is_seven_revolute_joints_and_two_fixed():
    names = chain_joint_names()
    assert len(names) == N_LINKS == len(_chain())
    assert names[:7] == [f"panda_joint{j}" for j in range(1, 8)]
    assert [a is None for _, a, _, _ in _chain()] == [False] * 7 + [True] * 2


def test_an_arm_as_built_is_the_nominal_chain_with_moved_joint_origins(rng):
    """pybullet's forward kinematics of the as-built file = an independent composition of the
    nominal joint origins moved by the errors (in each parent's frame), to 1e-12 m; the error
    moves the tag by ≈ its size (not zero, not ten times more)."""
    T_hand_tag, _ = tag_mount(0.2, [0.07, 0.0, 0.06])
    errors = rng.normal(0.0, 3e-4, (N_LINKS, 3))
    c = pb.connect(pb.DIRECT)
    try:
        built = Panda(c, 1 / 990, T_hand_tag, urdf=panda_urdf(errors))
        nominal = Panda(c, 1 / 990, T_hand_tag)
        for q in (Q, Q + rng.normal(0.0, 0.3, 7)):
            built.reset(q)
            nominal.reset(q)
            p, R = built.tag_pose()
            T = _fk(errors, q, T_hand_tag)
            assert np.allclose(p, T[:3, 3], atol=1e-12) and np.allclose(R, T[:3, :3], atol=1e-12)
            p0, _ = nominal.tag_pose()
            assert np.allclose(p0, _fk(np.zeros((N_LINKS, 3)), q, T_hand_tag)[:3, 3], atol=1e-12)
            assert 2e-4 < np.linalg.norm(p - p0) < 5e-3
    finally:
        pb.disconnect(c)


def test_the_numpy_model_of_an_arm_as_built_is_pybullets_and_moves_as_its_parents_say(rng):
    """PandaKinematics(…, link_errors) = pybullet's forward kinematics of the as-built file (to
    1e-12 m); a point after joint origin i moves by R_i d for a link error d there, R_i the
    parent link's orientation (parent_rotations: central differences, to 1e-9 m)."""
    from clhbvs.arm_model import PandaKinematics

    T_hand_tag, _ = tag_mount(0.2, [0.07, 0.0, 0.06])
    errors = rng.normal(0.0, 3e-4, (N_LINKS, 3))
    qs = np.array([Q, Q + rng.normal(0.0, 0.3, 7)])
    model = PandaKinematics(T_hand_tag, errors)
    p, R = model.batch(qs)[:2]
    c = pb.connect(pb.DIRECT)
    try:
        built = Panda(c, 1 / 990, T_hand_tag, urdf=panda_urdf(errors))
        for k, q in enumerate(qs):
            built.reset(q)
            p_pb, R_pb = built.tag_pose()
            np.testing.assert_allclose(p[k], p_pb, atol=1e-12)
            np.testing.assert_allclose(R[k], R_pb, atol=1e-12)
    finally:
        pb.disconnect(c)
    parents = model.parent_rotations(qs)
    assert parents.shape == (2, N_LINKS, 3, 3)
    h = 1e-6
    for i in range(N_LINKS):
        for a in range(3):
            e = np.zeros((N_LINKS, 3))
            e[i, a] = h
            plus = PandaKinematics(T_hand_tag, errors + e).batch(qs)[0]
            minus = PandaKinematics(T_hand_tag, errors - e).batch(qs)[0]
            np.testing.assert_allclose((plus - minus) / (2 * h), parents[:, i, :, a], atol=1e-9)


def test_the_nominal_arm_is_one_file():
    assert panda_urdf() == panda_urdf(np.zeros((N_LINKS, 3))) != panda_urdf(np.full((9, 3), 1e-4))


def _lab(**robot) -> dict:
    d = tiny_dict()
    d["robot"].update(robot)
    return d


def test_tag_and_link_errors_are_drawn_per_run_with_their_spread():
    """Over 400 seeds the drawn errors have the configured spreads (±10 %, ≈ 3σ of the sample
    std); the tag's points are a square of the drawn side; the plate's centre is where the
    drawn mount puts it; with the errors off the world holds the nominal tag and arm."""
    tag = {"size_m": 0.2, "center_in_hand_m": [0.07, 0.0, 0.06], "size_error_std_m": 2e-4,
           "mount_error_std_m": 5e-4, "mount_error_std_deg": 0.5}  # fmt: skip
    d = _lab(link_error_std_m=3e-4, tag=tag)
    sizes, centres, turns, links = [], [], [], []
    for seed in range(400):
        w = build_world(build_config({**d, "seed": seed}, "x"))
        side = np.linalg.norm(w.P_tag[1] - w.P_tag[0])
        assert side == pytest.approx(w.tag_size, rel=1e-12)
        R = w.T_hand_tag[:3, :3]
        sizes.append(w.tag_size - 0.2)
        centres.append(
            w.T_hand_tag[:3, 3] + R @ [w.tag_size / 2, w.tag_size / 2, 0] - [0.07, 0, 0.06]
        )
        R0, _ = tag_mount(0.2, [0.07, 0.0, 0.06])
        turn = R0[:3, :3].T @ R
        turns.append(np.rad2deg(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1, 1))))
        links.append(w.link_errors)
    assert np.std(sizes) == pytest.approx(2e-4, rel=0.1)
    assert np.std(centres, axis=0) == pytest.approx([5e-4] * 3, rel=0.1)
    # the angle of a rotation vector of iid N(0, σ²) axes: a Maxwell law, RMS √3 σ
    assert np.sqrt(np.mean(np.square(turns))) == pytest.approx(np.sqrt(3) * 0.5, rel=0.1)
    assert np.std(links) == pytest.approx(3e-4, rel=0.03)  # 400 × 27 draws
    w0 = build_world(build_config(tiny_dict(), "x"))
    T0, P0 = tag_mount(0.2, [0.07, 0.0, 0.06])
    assert np.array_equal(w0.T_hand_tag, T0) and np.array_equal(w0.P_tag, P0)
    assert not w0.link_errors.any() and w0.urdf == panda_urdf()


def test_the_lab_knows_the_nominal_tag_and_arm():
    """The lab's tag (its points, its mount) is the nominal one, whatever the tag as made; the
    calibration turns the joint reading into the hand pose with the URDF, not the arm as built."""
    tag = {"size_error_std_m": 1e-3, "mount_error_std_m": 1e-3, "mount_error_std_deg": 1.0}
    d = _lab(link_error_std_m=1e-3, joint_offset_std_rad=1e-4, tag=tag)
    d["calibration"].update(source="procedure", poses=3)
    cfg = build_config(d, "x")
    S = build_setup(cfg)
    T0, P0 = tag_mount(cfg.robot.tag.size_m, cfg.robot.tag.center_in_hand_m)
    assert np.array_equal(S.lab.P_tag, P0) and np.array_equal(S.lab.T_hand_tag, T0)
    assert not np.allclose(S.world.P_tag, P0) and not np.allclose(S.world.T_hand_tag, T0)
    obs = collect(cfg, S.world, S.lab.intrinsics, 3, np.random.default_rng(0))
    c = pb.connect(pb.DIRECT)
    try:
        nominal = Panda(c, 1 / 990, T0)
        built = Panda(c, 1 / 990, T0, urdf=S.world.urdf)
        for q, R_hand, p_hand in zip(obs.q_read, obs.B_R, obs.B_t, strict=True):
            nominal.reset(q)
            built.reset(q)
            assert np.array_equal(nominal.hand_pose()[0], p_hand)
            assert np.array_equal(nominal.hand_pose()[1], R_hand)
            assert np.linalg.norm(built.hand_pose()[0] - p_hand) > 5e-4
    finally:
        pb.disconnect(c)


def test_the_numpy_models_one_configuration_kinematics_are_pybullets(rng):
    """PandaKinematics.kinematics (one configuration, in floats: what the reachability check's
    IK calls) = pybullet's pose and Jacobians of the same arm, nominal and as built (1e-12)."""
    from clhbvs.arm_model import PandaKinematics

    T_hand_tag, _ = tag_mount(0.2, [0.07, 0.0, 0.06])
    c = pb.connect(pb.DIRECT)
    try:
        for errors in (None, rng.normal(0.0, 3e-4, (N_LINKS, 3))):
            model = PandaKinematics(T_hand_tag, errors)
            urdf = panda_urdf(np.zeros((N_LINKS, 3)) if errors is None else errors)
            built = Panda(c, 1 / 990, T_hand_tag, urdf=urdf)
            for _ in range(20):
                q9 = np.concatenate([rng.uniform(model.q_lower, model.q_upper), [0.02, 0.02]])
                a, b = model.kinematics(q9), built.kinematics_at(q9)
                for f in ("bx", "J_v", "J_w", "R_base_tag"):
                    np.testing.assert_allclose(getattr(a, f), getattr(b, f), atol=1e-12, err_msg=f)
                model.reset(q9)
                p, R = model.tag_pose()
                assert np.array_equal(p, a.bx[:3]) and np.array_equal(R, a.R_base_tag)
    finally:
        pb.disconnect(c)
