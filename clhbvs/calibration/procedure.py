"""Eye-to-hand calibration as in a lab: move the robot through M poses, image and detect the tag,
and hand what was seen to the solver (solve.py), which knows only K̂ and the tag's nominal size.
The result plays the paper's ViSP-calibrated D̂_r.

This module is the world side of the procedure: the simulated robot moves, the camera images the
tag (rendered images with the camera's sensor effects and lens), the encoders read the joints
with the arm's offsets and noise, and the lab's model of the arm (the URDF, not the arm as built)
turns the reading into the hand's pose. The poses are chosen as an operator would, looking at the
camera: the tag turned towards it.
"""

from __future__ import annotations

import numpy as np

from clhbvs._pybullet import pb
from clhbvs.calibration.file import write_calibration_file
from clhbvs.calibration.solve import CalibrationResult, Observations, solve, tag_pose
from clhbvs.camera import tag_facing_camera
from clhbvs.cameras import PinholeView, image_model, make_camera
from clhbvs.config import ExperimentConfig
from clhbvs.frames import rotvec_to_matrix
from clhbvs.lab import Intrinsics
from clhbvs.robot import Panda, solve_ik
from clhbvs.streams import stream
from clhbvs.world import World

POSE_BOX_M = ([-0.10, -0.15, -0.10], [0.10, 0.15, 0.10])  # around the path's start
POSE_TILT_DEG = 30.0  # each axis, about the tag turned squarely towards the camera


def collect(
    cfg: ExperimentConfig,
    world: World,
    intr: Intrinsics,
    n_poses: int,
    rng: np.random.Generator,
    max_tries: int = 400,
) -> Observations:
    """Up to ``n_poses`` poses in which the tag was detected and its pose found by PnP."""
    c = cfg.camera
    view = PinholeView(world.K, world.D, world.P_tag, c.width_px, c.height_px, world.dist)
    camera = make_camera(c, world.tag_size, view, rng, model=image_model())
    size = cfg.robot.tag.size_m  # the nominal size, as the lab knows it
    R0 = tag_facing_camera(world.D)  # the operator turns the tag towards the camera they see
    centre = np.asarray(cfg.trajectory.waypoints[0].position_m)
    sigma_q = np.deg2rad(cfg.calibration.joint_noise_std_deg)
    offset = world.joint_offsets
    obs = Observations()
    client = pb.connect(pb.DIRECT)
    try:
        robot = Panda(client, 1.0 / cfg.physics_hz, world.T_hand_tag, urdf=world.urdf)
        model = Panda(client, 1.0 / cfg.physics_hz, world.T_hand_tag)  # the lab's: the URDF's
        q_seed = np.array(cfg.robot.q0)
        for _ in range(max_tries):
            if len(obs) == n_poses:
                break
            p = centre + rng.uniform(*POSE_BOX_M)
            R = rotvec_to_matrix(rng.uniform(-1, 1, 3) * np.deg2rad(POSE_TILT_DEG)) @ R0
            q, err = solve_ik(robot, p, R, q_seed)
            if err > 1e-5:
                continue
            p_tag, R_base_tag = robot.tag_pose()
            camera.reset()  # static poses: search the whole frame
            pixels = camera.observe(p_tag, R_base_tag).observation.pixels
            if pixels is None:
                continue
            A = tag_pose(intr, size, pixels)
            if A is None:
                continue
            # the robot is at q; it reports q + offset + noise, and the hand pose is what the
            # lab's kinematic model computes from that reading (any hand-fixed frame will do)
            q_read = q + offset + (rng.normal(0.0, sigma_q, 7) if sigma_q > 0 else 0.0)
            model.reset(q_read)
            p_hand, R_hand = model.hand_pose()
            obs.A_R.append(A[0])
            obs.A_t.append(A[1])
            obs.B_R.append(R_hand)
            obs.B_t.append(p_hand)
            obs.pixels.append(pixels)
            obs.q_read.append(q_read)
            q_seed = q
    finally:
        pb.disconnect(client)
    return obs


def calibrate(
    cfg: ExperimentConfig,
    world: World,
    intrinsics: Intrinsics,
    P_tag: np.ndarray,
    n_poses: int | None = None,
    method: str | None = None,
) -> CalibrationResult:
    """The procedure in ``world`` (``calibration.poses``, ``.method`` unless given; its own
    random stream of ``calibration.seed``), solved from the lab's K̂ and nominal tag P_tag."""
    cal = cfg.calibration
    if (method or cal.method) == "visp":  # before the work, not after it
        from clhbvs.options import ConfigError
        from clhbvs.visp import INSTALL, available

        if not available():
            raise ConfigError(f"calibration.method: visp: {INSTALL}")
    intr, obs = observe(cfg, world, intrinsics, n_poses)
    if (method or cal.method) == "visp":
        from clhbvs.calibration.visp_solver import solve_visp

        return solve_visp(intr, P_tag, obs)
    return solve(intr, P_tag, obs, method or cal.method)


def observe(
    cfg: ExperimentConfig, world: World, intrinsics: Intrinsics, n_poses: int | None = None
) -> tuple[Intrinsics, Observations]:
    """The procedure's observations (its own random stream of ``calibration.seed``) and the
    intrinsics the solver undistorts them with."""
    cal = cfg.calibration
    rng = stream("calibration_procedure", cal.seed)
    # the lens as the lab models it, or (undistort: false) none: the raw pixels as a pinhole's
    intr = intrinsics if cal.undistort else Intrinsics(intrinsics.K, (0.0,) * 5)
    return intr, collect(cfg, world, intr, n_poses or cal.poses, rng)


def write_calibration(path, result: CalibrationResult, cfg: ExperimentConfig, truth: dict) -> None:
    doc = {
        "method": result.method,
        "n_poses": result.n_poses,
        "D_ref": [[float(v) for v in row] for row in result.D],
        "d34": float(result.D[2, 3]),
        "residuals_px": result.residuals_px,
        "residual_rms_px": float(np.sqrt(np.mean(np.square(result.residuals_px)))),
        "camera_model": image_model(),
        "sensor_noise_std_gray": cfg.camera.sensor.noise_std_gray,
        "tag_size_m": cfg.robot.tag.size_m,
        # known only because this is a simulation: the estimate against the simulator's truth
        "simulation_check": truth,
    }
    write_calibration_file(path, doc)
