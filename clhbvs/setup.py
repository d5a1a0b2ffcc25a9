"""What is built before the loop, from the config alone: true and calibrated extrinsics, the
tag, the desired trajectory, the reference image, n_r; and every check made before a run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from clhbvs._pybullet import pb
from clhbvs.calibration import procedure_calibration
from clhbvs.calibration_file import file_digest, load_calibration
from clhbvs.camera import Lens, project, tag_facing_camera, theta_from_D
from clhbvs.config import ConfigError, ExperimentConfig
from clhbvs.estimators import initial_theta
from clhbvs.frames import rotvec_to_matrix
from clhbvs.measurement import HomographyMeasurer
from clhbvs.robot import Panda, solve_ik
from clhbvs.scene import Scene, build_scene
from clhbvs.sensing import faces_camera, in_image
from clhbvs.trajectory import Excitation, TagTrajectory


@dataclass(frozen=True)
class Setup:
    """Everything fixed before the loop starts (derived from the config alone)."""

    K: np.ndarray  # the intrinsics the controller uses: the calibrated K̂
    K_true: np.ndarray  # the camera's own (camera.K)
    lens: Lens  # raw image ↔ the controller's undistorted pixels
    D_true: np.ndarray
    D_ref: np.ndarray  # calibrated reference D̂_r
    D_desired: np.ndarray  # the extrinsics the desired image trajectory is made through
    d34_used: float
    theta0: np.ndarray
    P_tag: np.ndarray  # (4, 3) in the tag frame
    T_hand_tag: np.ndarray
    trajectory: TagTrajectory  # the designed desired tag pose in {B} (Fig. 3)
    R_base_tag_ref: np.ndarray  # orientation of ℵ_r (the reference tag pose) in {B}
    R_cam_tag_ref: np.ndarray  # orientation of ℵ_r in {C}, as seen through D_desired
    z_ref: float  # depth of Q_r1 through D_desired
    p_ref: np.ndarray  # (4, 2) reference pixels p_ri: the reference image, true camera
    n_r: np.ndarray  # reference-plane normal inferred from the desired image trajectory


def calibrated_reference(D_true: np.ndarray, rot_deg: float, trans_m: float, seed: int):
    """D̂_r: the true extrinsics perturbed by a seeded rotation and translation of given sizes."""
    rng = np.random.default_rng([seed, 7919])
    axis, direction = rng.normal(size=3), rng.normal(size=3)
    R = rotvec_to_matrix(axis / np.linalg.norm(axis) * np.deg2rad(rot_deg)) @ D_true[:, :3]
    t = D_true[:, 3] + direction / np.linalg.norm(direction) * trans_m
    return np.hstack([R, t[:, None]])


def _calibrated_extrinsics(cfg: ExperimentConfig, scene: Scene) -> np.ndarray:
    """D̂_r: from calibration.file, from the calibration procedure run in this lab (cached),
    or the seeded perturbation of the truth."""
    cal = cfg.calibration
    if cal.file is not None:
        try:
            D = load_calibration(cal.file)
        except ValueError as exc:
            raise ConfigError(f"calibration.file: {exc}") from None
        if cal.file_sha256 is not None and file_digest(cal.file) != cal.file_sha256:
            raise ConfigError(
                f"calibration.file: {cal.file} is not the file this config was made with "
                f"(its sha256 is {file_digest(cal.file)[:12]}…, the config records "
                f"{cal.file_sha256[:12]}…)"
            )
        return D
    if cal.source == "procedure":
        return procedure_calibration(cfg, scene)
    return calibrated_reference(
        scene.D_true, cal.rotation_error_deg, cal.translation_error_m, cal.seed
    )


def _d34(cfg: ExperimentConfig, D_true: np.ndarray, D_ref: np.ndarray) -> float:
    est = cfg.estimator
    if est.d34 == "reference":
        d34 = float(D_ref[2, 3])
    elif est.d34 == "truth":
        d34 = float(D_true[2, 3])
    else:
        d34 = float(est.d34)
    return d34 * est.d34_scale


def _trajectory(cfg: ExperimentConfig, R0: np.ndarray) -> TagTrajectory:
    tr = cfg.trajectory
    wps = tr.waypoints
    excs = tr.excitation if isinstance(tr.excitation, list) else [tr.excitation]
    return TagTrajectory(
        times=[w.t_s for w in wps],
        positions=[w.position_m for w in wps],
        rotvecs=[np.deg2rad(w.rotation_deg) for w in wps],
        R0=R0,
        excitations=[
            Excitation(
                x.from_s,
                x.until_s,
                np.asarray(x.position_amplitude_m),
                np.deg2rad(x.rotation_amplitude_deg),
                np.asarray(x.frequency_hz),
            )
            for x in excs
        ],
    )


def _plane_normal(cfg, K, D, P_tag, traj, p_ref) -> np.ndarray:
    """n_r from the desired image trajectory made through D (no ground truth), which must stay
    in view, against the reference image p_ref."""
    measurer = HomographyMeasurer(K, p_ref)
    frames = []
    for t in np.linspace(0.0, cfg.duration_s, 61):
        s = traj.sample(float(t))
        pix, z = project(K, D, s.p + P_tag @ s.R.T)
        if in_image(pix, z, cfg.camera.width_px, cfg.camera.height_px) and faces_camera(
            D, s.p, s.R
        ):
            frames.append(pix)
        elif not cfg.trajectory.allow_leaving_view:
            raise ConfigError(
                f"trajectory: the desired tag leaves the camera's view at t = {t:.1f} s "
                "(set trajectory.allow_leaving_view: true if that is intended)"
            )
    return measurer.fix_normal(frames)


def build_setup(cfg: ExperimentConfig) -> Setup:
    scene = build_scene(cfg)
    K, K_true, lens, D_true = scene.K, scene.K_true, scene.lens, scene.D_true
    P_tag, T_hand_tag = scene.P_tag, scene.T_hand_tag
    D_ref = _calibrated_extrinsics(cfg, scene)
    theta0 = initial_theta(cfg.estimator, theta_from_D(D_ref))
    R0 = tag_facing_camera(D_true)  # nominal tag orientation
    traj = _trajectory(cfg, R0)
    ref = cfg.trajectory.reference or cfg.trajectory.waypoints[0]
    R_base_tag_ref = rotvec_to_matrix(np.deg2rad(ref.rotation_deg)) @ R0
    P_ref_base = np.asarray(ref.position_m) + P_tag @ R_base_tag_ref.T
    p_ref, z_all = project(K_true, D_true, P_ref_base)  # the reference image, taken in the lab
    p_ref = lens.raw(p_ref)
    if not in_image(p_ref, z_all, cfg.camera.width_px, cfg.camera.height_px):
        raise ConfigError("trajectory.reference: the reference tag pose is not inside the image")
    p_ref = lens.to_controller(p_ref)  # as the controller reads it
    # desired features: through D̂_r, what a user knows (or the truth, the idealised study)
    D_desired = D_ref if cfg.trajectory.desired_through == "reference" else D_true
    _, z_ref = project(K, D_desired, P_ref_base[:1])
    _, z_cal = project(K, D_ref, P_ref_base)
    if np.any(z_cal <= 0):
        raise ConfigError(
            "calibration: D̂_r puts the reference tag behind the camera (depths "
            f"{np.round(z_cal, 3).tolist()} m): it is not a calibration of this camera"
        )
    n_r = _plane_normal(cfg, K, D_desired, P_tag, traj, p_ref)
    _check_start(cfg, K_true, D_true, T_hand_tag, P_tag, traj)
    return Setup(
        K=K,
        K_true=K_true,
        lens=lens,
        D_true=D_true,
        D_ref=D_ref,
        D_desired=D_desired,
        d34_used=_d34(cfg, D_true, D_ref),
        theta0=theta0,
        P_tag=P_tag,
        T_hand_tag=T_hand_tag,
        trajectory=traj,
        R_base_tag_ref=R_base_tag_ref,
        R_cam_tag_ref=D_desired[:, :3] @ R_base_tag_ref,
        z_ref=float(z_ref[0]),
        p_ref=p_ref,
        n_r=n_r,
    )


REACH_SAMPLE_S = 0.5
REACH_TOL = 2e-3  # ‖(position error m, rotation error rad)‖ accepted from the IK


def _check_reachable(cfg: ExperimentConfig, robot: Panda, traj: TagTrajectory, q0) -> None:
    """Every desired tag pose (sampled every 0.5 s) has an IK solution within the joint limits
    (continuation from q0), so an unreachable trajectory is refused before running."""
    q = np.array(q0, float)
    for t in np.arange(0.0, cfg.duration_s + 1e-9, REACH_SAMPLE_S):
        s = traj.sample(float(t))
        q, err = solve_ik(robot, s.p, s.R, q)
        if err > REACH_TOL:
            raise ConfigError(
                f"trajectory: the desired pose at t = {t:.1f} s (Q_e at "
                f"{np.round(s.p, 3).tolist()} m) is out of the Panda's reach within its joint "
                f"limits (best IK error {err:.3g}); set trajectory.check_reachability: false "
                "to run anyway"
            )


def _check_start(cfg: ExperimentConfig, K, D_true, T_hand_tag, P_tag, traj) -> None:
    """robot.q0 within the joint limits and the tag in view of the camera at the start."""
    client = pb.connect(pb.DIRECT)
    try:
        robot = Panda(client, 1.0 / cfg.physics_hz, T_hand_tag)
        q0 = np.array(cfg.robot.q0)
        bad = np.nonzero((q0 < robot.q_lower) | (q0 > robot.q_upper))[0]
        if len(bad):
            j = int(bad[0])
            raise ConfigError(
                f"robot.q0.{j}: {q0[j]:g} rad is outside the joint limits "
                f"[{robot.q_lower[j]:g}, {robot.q_upper[j]:g}]"
            )
        robot.reset(q0)
        p, R = robot.tag_pose()
        pix, z = project(K, D_true, p + P_tag @ R.T)
        if cfg.trajectory.check_reachability:
            _check_reachable(cfg, robot, traj, q0)
        if not (
            in_image(pix, z, cfg.camera.width_px, cfg.camera.height_px)
            and faces_camera(D_true, p, R)
        ):
            raise ConfigError(
                "robot.q0: the tag is not in view of the camera at the start (it must lie "
                "inside the image and face the camera; its corners project to "
                f"{np.round(pix, 1).tolist()} px, depths {np.round(z, 3).tolist()} m, image "
                f"{cfg.camera.width_px}×{cfg.camera.height_px})"
            )
    finally:
        pb.disconnect(client)
