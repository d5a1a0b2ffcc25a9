"""What is built before the loop, from the config alone: the world (the simulator's truth), what
the lab knows of it (its calibrations, the plan, the reference image it measured), and every
check made before a run.

The lab's knowledge is made as a lab makes it: K̂ and D̂_r are the outcomes of simulated
calibrations (a seeded error of the configured size, or the calibration procedure run in this
world), the reference image is taken through the camera model. The truth enters the lab only
where the config asks for an idealisation (``Lab.oracles``).
"""

from __future__ import annotations

import numpy as np

from clhbvs.arm_model import PandaKinematics
from clhbvs.calibration.cache import procedure_calibration
from clhbvs.calibration.file import load_calibration
from clhbvs.calibration.procedure import calibrate
from clhbvs.calibration.solve import CalibrationResult
from clhbvs.camera import (
    camera_centre,
    look_at_extrinsics,
    project,
    tag_facing_camera,
    theta_from_D,
)
from clhbvs.cameras import PinholeView, faces_camera, in_image, make_camera
from clhbvs.config import ExperimentConfig
from clhbvs.experiment import Setup
from clhbvs.frames import rotvec_to_matrix
from clhbvs.lab import Intrinsics, Lab
from clhbvs.measurement import HomographyMeasurer
from clhbvs.options import ConfigError
from clhbvs.robot import REACH_TOL, solve_ik, tag_mount
from clhbvs.rundir import file_digest
from clhbvs.streams import stream
from clhbvs.trajectory import TagTrajectory, build_trajectory
from clhbvs.urdf import N_LINKS
from clhbvs.world import World

REACH_SAMPLE_S = 0.5
# the least a tag can span in the image: a tag of 6 × 6 data cells with its border is 8 cells
# a side, and no detector reads less than a pixel a cell (smaller, the homography is noise)
MIN_TAG_PX = 8.0


def build_world(cfg: ExperimentConfig) -> World:
    """The simulator's truth: the camera as placed, its intrinsics and lens, the tag as
    mounted, the arm's joint offsets (drawn once per run)."""
    try:
        D = look_at_extrinsics(np.array(cfg.camera.position_m), np.array(cfg.camera.look_at_m))
    except ValueError as exc:
        raise ConfigError(f"camera: {exc}") from None
    size, T_hand_tag, P_tag = _tag_as_mounted(cfg)
    r = cfg.robot
    offsets = stream("joint_offsets", cfg.seed).normal(0.0, r.joint_offset_std_rad, 7)
    links = stream("link_lengths", cfg.seed).normal(0.0, r.link_error_std_m, (N_LINKS, 3))
    K = np.array(cfg.camera.K)
    return World(D, K, tuple(cfg.camera.distortion), size, P_tag, T_hand_tag, offsets, links)


def _tag_as_mounted(cfg: ExperimentConfig) -> tuple[float, np.ndarray, np.ndarray]:
    """(the true side, T_hand_tag, P_tag) of the tag as made and mounted: the nominal ones moved
    by draws of the configured errors (robot.tag.*_error_std_*)."""
    tag = cfg.robot.tag
    if not (tag.size_error_std_m or tag.mount_error_std_m or tag.mount_error_std_deg):
        return (tag.size_m, *tag_mount(tag.size_m, tag.center_in_hand_m))
    rng = stream("tag_as_made", cfg.seed)
    size = tag.size_m + rng.normal(0.0, tag.size_error_std_m)
    centre = np.asarray(tag.center_in_hand_m) + rng.normal(0.0, tag.mount_error_std_m, 3)
    turn = np.deg2rad(rng.normal(0.0, tag.mount_error_std_deg, 3))
    return (size, *tag_mount(size, centre, turn))


def lab_intrinsics(cfg: ExperimentConfig) -> Intrinsics:
    """(K̂, distortion estimate): the lab's intrinsic calibration (lab.Intrinsics.drawn)."""
    return Intrinsics.drawn(cfg.calibration, cfg.camera.K, cfg.camera.distortion)


def perturbed_extrinsics(D_true: np.ndarray, rot_deg: float, trans_m: float, seed: int):
    """D̂_r of a calibration whose error has these sizes: the true extrinsics perturbed by a
    seeded rotation and translation."""
    rng = stream("calibration_perturbation", seed)
    axis, direction = rng.normal(size=3), rng.normal(size=3)
    R = rotvec_to_matrix(axis / np.linalg.norm(axis) * np.deg2rad(rot_deg)) @ D_true[:, :3]
    t = D_true[:, 3] + direction / np.linalg.norm(direction) * trans_m
    return np.hstack([R, t[:, None]])


def _calibrated_extrinsics(cfg, world: World, intr: Intrinsics, P_tag) -> np.ndarray:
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
        return procedure_calibration(cfg, world, intr, P_tag)
    return perturbed_extrinsics(world.D, cal.rotation_error_deg, cal.translation_error_m, cal.seed)


def _d34(cfg: ExperimentConfig, D_true: np.ndarray, D_ref: np.ndarray) -> float:
    est = cfg.estimator
    if est.d34 == "reference":
        d34 = float(D_ref[2, 3])
    elif est.d34 == "truth":
        d34 = float(D_true[2, 3])
    else:
        d34 = float(est.d34)
    return d34 * est.d34_scale


def _plane_normal(cfg, K, D, P_tag, traj: TagTrajectory, p_ref) -> np.ndarray:
    """n_r from the desired image trajectory made through D (what the lab knows), which must
    stay in view, against the reference image p_ref."""
    measurer = HomographyMeasurer(K, p_ref)
    frames = []
    times = np.linspace(0.0, cfg.duration_s, 61)
    for t, s in zip(times, traj.sample_many(times)):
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


def _reference_image(cfg, world: World, intr: Intrinsics, p_base, R_base_tag) -> np.ndarray:
    """The reference image p_ri in the controller's pixels: the tag at the reference pose
    through the true camera — the mean of ``trajectory.reference_frames`` frames of the camera
    model (with the noise of its own stream), or for ``reference_image: exact`` the exact
    projection."""
    c = cfg.camera
    view = PinholeView(world.K, world.D, world.P_tag, c.width_px, c.height_px, world.dist)
    pix, z = view.truth(p_base, R_base_tag)
    if not in_image(pix, z, c.width_px, c.height_px):
        raise ConfigError("trajectory.reference: the reference tag pose is not inside the image")
    side = min(np.linalg.norm(a - b) for i, a in enumerate(pix) for b in pix[i + 1 :])
    if side < MIN_TAG_PX:
        raise ConfigError(
            f"robot.tag.size_m: a {cfg.robot.tag.size_m:g}-m tag is {side:.2g} px across in "
            f"the reference image; at least {MIN_TAG_PX:g} px between any two corners"
        )
    if cfg.trajectory.reference_image == "measured":
        camera = make_camera(c, world.tag_size, view, stream("reference_image", cfg.seed))
        n = cfg.trajectory.reference_frames
        frames = [camera.observe(p_base, R_base_tag).observation for _ in range(n)]
        seen = [o.pixels for o in frames if o.pixels is not None]
        if not seen:
            raise ConfigError(
                f"trajectory.reference: the camera does not see the tag there ({frames[0].reason})"
            )
        pix = seen[0] if len(seen) == 1 else np.mean(seen, axis=0)
    return intr.to_controller(pix)


def build_lab(cfg: ExperimentConfig, world: World) -> Lab:
    """What the lab knows before the loop: its calibrations, the plan and the reference."""
    tag = cfg.robot.tag
    T_hand_tag, P_tag = tag_mount(tag.size_m, tag.center_in_hand_m)  # nominal
    intr = lab_intrinsics(cfg)
    D_ref = _calibrated_extrinsics(cfg, world, intr, P_tag)
    return plan_lab(cfg, world, intr, D_ref, P_tag, T_hand_tag)


def plan_lab(cfg, world: World, intr: Intrinsics, D_ref, P_tag, T_hand_tag) -> Lab:
    """The lab with the calibrations ``intr`` (K̂, lens) and ``D_ref`` (D̂_r): its plan (the
    trajectory, the desired features' extrinsics, n_r) and the reference image it takes in
    ``world``."""
    K, oracles, tr = intr.K, [], cfg.trajectory
    R0 = tag_facing_camera(D_ref)  # the nominal tag orientation: facing the camera it knows
    if tr.orientation_from == "truth":
        R0 = tag_facing_camera(world.D)
        oracles.append("trajectory.orientation_from")
    traj = build_trajectory(tr, R0)
    ref = tr.reference_pose
    R_base_tag_ref = rotvec_to_matrix(np.deg2rad(ref.rotation_deg)) @ R0
    P_ref_base = np.asarray(ref.position_m) + P_tag @ R_base_tag_ref.T
    p_ref = _reference_image(cfg, world, intr, P_ref_base[0], R_base_tag_ref)
    if tr.reference_image == "exact":
        oracles.append("trajectory.reference_image")
    # desired features: through D̂_r, what a user knows (or the truth, the idealised study)
    D_desired = D_ref
    if cfg.trajectory.desired_through == "truth":
        D_desired = world.D.copy()
        oracles.append("trajectory.desired_through")
    if cfg.estimator.d34 == "truth":
        oracles.append("estimator.d34")
    _, z_ref = project(K, D_desired, P_ref_base[:1])
    _, z_cal = project(K, D_ref, P_ref_base)
    if np.any(z_cal <= 0):
        raise ConfigError(
            "calibration: D̂_r puts the reference tag behind the camera (depths "
            f"{np.round(z_cal, 3).tolist()} m): it is not a calibration of this camera"
        )
    return Lab(
        intrinsics=intr,
        width=cfg.camera.width_px,
        height=cfg.camera.height_px,
        D_ref=D_ref,
        D_desired=D_desired,
        d34=_d34(cfg, world.D, D_ref),
        theta0=cfg.estimator.initial_theta(theta_from_D(D_ref)),
        P_tag=P_tag,
        T_hand_tag=T_hand_tag,
        trajectory=traj,
        R_base_tag_ref=R_base_tag_ref,
        R_cam_tag_ref=D_desired[:, :3] @ R_base_tag_ref,
        z_ref=float(z_ref[0]),
        p_ref=p_ref,
        P_ref_base=P_ref_base,
        n_r=_plane_normal(cfg, K, D_desired, P_tag, traj, p_ref),
        oracles=tuple(oracles),
    )


def believed_world(cfg: ExperimentConfig, lab: Lab) -> World:
    """The world as the lab believes it is: the camera at D̂_r with K̂ and its lens model, the
    nominal tag and arm (no joint offsets). What the excitation design simulates."""
    dist = lab.intrinsics.dist
    nominal_arm = (np.zeros(7), np.zeros((N_LINKS, 3)))
    return World(
        lab.D_ref, lab.K, dist, cfg.robot.tag.size_m, lab.P_tag, lab.T_hand_tag, *nominal_arm
    )


def believed_config(cfg: ExperimentConfig, lab: Lab) -> ExperimentConfig:
    """``cfg`` with what it says of the world replaced by the lab's belief: the camera's K,
    lens and placement by K̂, its lens estimate and D̂_r's centre and optical axis, the arm's
    joint offsets by none. What the excitation design is given to read."""
    R, c = lab.D_ref[:, :3], camera_centre(lab.D_ref)
    camera = cfg.camera.model_copy(
        update={
            "K": lab.K.tolist(),
            "distortion": list(lab.intrinsics.dist),
            "position_m": c.tolist(),
            "look_at_m": (c + R[2]).tolist(),
        }
    )
    robot = cfg.robot.model_copy(update={"joint_offset_std_rad": 0.0})
    return cfg.model_copy(update={"camera": camera, "robot": robot})


def believed_setup(cfg: ExperimentConfig, lab: Lab) -> Setup:
    """``cfg``'s experiment in the world the lab believes in, with the lab's calibrations (so
    its plan, reference image and n_r follow ``cfg``'s trajectory), checked as a run is."""
    world = believed_world(cfg, lab)
    planned = plan_lab(cfg, world, lab.intrinsics, lab.D_ref, lab.P_tag, lab.T_hand_tag)
    check_start(cfg, world, planned.trajectory)
    return Setup(world, planned)


def build_setup(cfg: ExperimentConfig) -> Setup:
    """The world, the lab, and every check made before a run (ConfigError names the field)."""
    world = build_world(cfg)
    lab = build_lab(cfg, world)
    check_start(cfg, world, lab.trajectory)
    return Setup(world, lab)


def _check_reachable(cfg: ExperimentConfig, arm, traj: TagTrajectory, q0) -> None:
    """Every desired tag pose (sampled every 0.5 s) has an IK solution within the joint limits
    (continuation from q0), so an unreachable trajectory is refused before running."""
    q = np.array(q0, float)
    times = np.arange(0.0, cfg.duration_s + 1e-9, REACH_SAMPLE_S)
    for t, s in zip(times, traj.sample_many(times)):
        q, err = solve_ik(arm, s.p, s.R, q)
        if err > REACH_TOL:
            raise ConfigError(
                f"trajectory: the desired pose at t = {t:.1f} s (Q_e at "
                f"{np.round(s.p, 3).tolist()} m) is out of the Panda's reach within its joint "
                f"limits (best IK error {err:.3g}); set trajectory.check_reachability: false "
                "to run anyway"
            )


def check_start(cfg: ExperimentConfig, world: World, traj: TagTrajectory) -> None:
    """robot.q0 within the joint limits and the tag in view of the camera at the start; the
    trajectory reachable (trajectory.check_reachability). The arm's kinematics from its URDF
    (arm_model.py: no simulator is started)."""
    arm = PandaKinematics(world.T_hand_tag)
    q0 = np.array(cfg.robot.q0)
    bad = np.nonzero((q0 < arm.q_lower) | (q0 > arm.q_upper))[0]
    if len(bad):
        j = int(bad[0])
        raise ConfigError(
            f"robot.q0.{j}: {q0[j]:g} rad is outside the joint limits "
            f"[{arm.q_lower[j]:g}, {arm.q_upper[j]:g}]"
        )
    arm.reset(q0)
    p, R = arm.tag_pose()
    pix, z = project(world.K, world.D, p + world.P_tag @ R.T)
    if cfg.trajectory.check_reachability:
        _check_reachable(cfg, arm, traj, q0)
    if not (
        in_image(pix, z, cfg.camera.width_px, cfg.camera.height_px) and faces_camera(world.D, p, R)
    ):
        raise ConfigError(
            "robot.q0: the tag is not in view of the camera at the start (it must lie "
            "inside the image and face the camera; its corners project to "
            f"{np.round(pix, 1).tolist()} px, depths {np.round(z, 3).tolist()} m, image "
            f"{cfg.camera.width_px}×{cfg.camera.height_px})"
        )


def calibrate_lab(
    cfg: ExperimentConfig, n_poses: int | None = None, method: str | None = None
) -> tuple[CalibrationResult, dict]:
    """`clhbvs calibrate`: the calibration procedure in ``cfg``'s world, with its calibration
    settings unless ``n_poses`` or ``method`` say otherwise (with both as configured, the
    D̂_r of ``calibration.source: procedure``). Returns (result, its errors against the
    simulator's truth)."""
    world = build_world(cfg)
    tag = cfg.robot.tag
    _, P_tag = tag_mount(tag.size_m, tag.center_in_hand_m)  # nominal
    result = calibrate(cfg, world, lab_intrinsics(cfg), P_tag, n_poses, method)
    return result, result.errors_against(world.D)
