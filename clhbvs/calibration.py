"""Eye-to-hand calibration as in a lab: move the robot through M poses, image and detect the tag,
estimate its pose from its known size (solvePnP, IPPE_SQUARE), solve the robot-world/hand-eye
problem with OpenCV. The result plays the paper's ViSP-calibrated D̂_r.

With the tag on the hand and the camera fixed: T_cam_tag,i = T_cam_base · T_base_hand,i ·
T_hand_tag, i.e. OpenCV's A_i X = Z B_i with A_i = T_cam_tag,i ("world2cam"), B_i =
T_base_hand,i ("base2gripper"), Z = T_cam_base ("gripper2cam") and X = T_tag_hand.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import least_squares

from clhbvs import __version__
from clhbvs._pybullet import pb
from clhbvs.calibration_file import load_calibration, write_calibration_file
from clhbvs.camera import camera_centre, project, tag_facing_camera
from clhbvs.config import ConfigError, ExperimentConfig
from clhbvs.frames import matrix_to_rotvec, rotvec_to_matrix
from clhbvs.robot import JointReading, Panda, solve_ik
from clhbvs.scene import Scene, build_scene
from clhbvs.sensing import make_camera

METHODS = {"shah": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH, "li": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI}


@dataclass
class CalibrationResult:
    D: np.ndarray  # estimated [R_cam_base, t_cam_base]
    T_hand_tag: np.ndarray
    residuals_px: list[float]  # per pose: RMS reprojection of the 4 corners
    n_poses: int
    method: str

    def errors_against(self, D_true: np.ndarray) -> dict:
        R_err = self.D[:, :3] @ D_true[:, :3].T
        c_est, c_true = camera_centre(self.D), camera_centre(D_true)
        return {
            "rotation_error_deg": float(np.rad2deg(np.linalg.norm(matrix_to_rotvec(R_err)))),
            "translation_error_mm": float(1e3 * np.linalg.norm(self.D[:, 3] - D_true[:, 3])),
            "camera_centre_error_mm": float(1e3 * np.linalg.norm(c_est - c_true)),
            "d34_error_mm": float(1e3 * (self.D[2, 3] - D_true[2, 3])),
        }


def _object_points(size: float) -> np.ndarray:
    """IPPE_SQUARE order (TL, TR, BR, BL, centred) ↔ our Q_4, Q_3, Q_2, Q_1 (tag frame)."""
    h = size / 2
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], float)


def calibrate(
    cfg: ExperimentConfig,
    n_poses: int,
    rng: np.random.Generator,
    method: str = "shah",
    max_tries: int = 400,
) -> CalibrationResult:
    S = build_scene(cfg)
    camera = make_camera(cfg, S, rng, model="rendered")
    offset = JointReading(0.0, cfg.robot.joint_offset_std_rad, cfg.seed).offset  # the arm's
    size = cfg.robot.tag.size_m
    obj = _object_points(size)
    K = S.K
    R0 = tag_facing_camera(S.D_true)
    centre = np.asarray(cfg.trajectory.waypoints[0].position_m)
    A_R, A_t, B_R, B_t, img_pts = [], [], [], [], []
    client = pb.connect(pb.DIRECT)
    try:
        robot = Panda(client, 1.0 / cfg.physics_hz, S.T_hand_tag)
        q_seed = np.array(cfg.robot.q0)
        for _ in range(max_tries):
            if len(A_R) == n_poses:
                break
            p = centre + rng.uniform([-0.10, -0.15, -0.10], [0.10, 0.15, 0.10])
            R = rotvec_to_matrix(rng.uniform(-1, 1, 3) * np.deg2rad(30.0)) @ R0
            q, err = solve_ik(robot, p, R, q_seed)
            if err > 1e-5:
                continue
            p_tag, R_base_tag = robot.tag_pose()
            camera.forget_track()  # static poses: search the whole frame
            obs = camera.observe(p_tag, R_base_tag)
            if obs.pixels is None:
                continue
            corners = obs.pixels[[3, 2, 1, 0]]  # Q4, Q3, Q2, Q1 = TL, TR, BR, BL
            ok, rvec, tvec = cv2.solvePnP(obj, corners, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if not ok:
                continue
            R_ct = cv2.Rodrigues(rvec)[0]
            # the tag frame's origin is Q_1 = (−s/2, −s/2) of the centred PnP frame
            t_ct = tvec.reshape(3) + R_ct @ np.array([-size / 2, -size / 2, 0.0])
            sigma_q = np.deg2rad(cfg.calibration.joint_noise_std_deg)
            if sigma_q > 0 or offset.any():  # the robot is at q; it reports q + offset + noise
                noise = rng.normal(0.0, sigma_q, 7) if sigma_q > 0 else 0.0
                robot.reset(q + offset + noise)
            p_hand, R_hand = robot.hand_pose()  # any fixed hand-attached frame will do
            A_R.append(R_ct)
            A_t.append(t_ct)
            B_R.append(R_hand)
            B_t.append(p_hand)
            img_pts.append(obs.pixels)
            q_seed = q
    finally:
        pb.disconnect(client)
    if len(A_R) < 3:
        raise RuntimeError(f"only {len(A_R)} usable calibration poses (need ≥ 3)")
    col = (
        [np.asarray(t, float).reshape(3, 1) for t in A_t],
        [np.asarray(t, float).reshape(3, 1) for t in B_t],
    )
    R_tag_hand, t_tag_hand, R_cb, t_cb = cv2.calibrateRobotWorldHandEye(
        A_R, col[0], B_R, col[1], method=METHODS[method]
    )
    D = np.hstack([R_cb, t_cb.reshape(3, 1)])
    T_tag_hand = np.eye(4)
    T_tag_hand[:3, :3], T_tag_hand[:3, 3] = R_tag_hand, t_tag_hand.reshape(3)
    T_hand_tag = np.linalg.inv(T_tag_hand)
    D, T_hand_tag = _refine(K, S.P_tag, B_R, B_t, img_pts, D, T_hand_tag)
    residuals = [
        float(np.sqrt(np.mean(r.reshape(-1, 2) ** 2)))
        for r in _reprojection(K, S.P_tag, B_R, B_t, img_pts, D, T_hand_tag)
    ]
    return CalibrationResult(
        D,
        T_hand_tag,
        residuals,
        len(A_R),
        f"opencv-robot-world-hand-eye-{method}+reprojection-refinement",
    )


def _reprojection(K, P_tag, B_R, B_t, img_pts, D, T_hand_tag) -> list[np.ndarray]:
    out = []
    for Rb, tb, pix in zip(B_R, B_t, img_pts):
        R_bt = Rb @ T_hand_tag[:3, :3]
        p_bt = Rb @ T_hand_tag[:3, 3] + tb
        pred, _ = project(K, D, p_bt + P_tag @ R_bt.T)
        out.append((pred - pix).reshape(-1))
    return out


def _refine(K, P_tag, B_R, B_t, img_pts, D0, T0):
    """Bundle adjustment of both unknown transforms on the corner reprojection error (what
    ViSP's calibration does after its closed-form start), Levenberg–Marquardt."""

    def unpack(x):
        D = np.hstack([rotvec_to_matrix(x[0:3]), x[3:6, None]])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = rotvec_to_matrix(x[6:9]), x[9:12]
        return D, T

    x0 = np.concatenate(
        [matrix_to_rotvec(D0[:, :3]), D0[:, 3], matrix_to_rotvec(T0[:3, :3]), T0[:3, 3]]
    )
    sol = least_squares(
        lambda x: np.concatenate(_reprojection(K, P_tag, B_R, B_t, img_pts, *unpack(x))),
        x0,
        method="lm",
    )
    return unpack(sol.x)


def write_calibration(path, result: CalibrationResult, cfg: ExperimentConfig, truth: dict) -> None:
    doc = {
        "method": result.method,
        "n_poses": result.n_poses,
        "D_ref": [[float(v) for v in row] for row in result.D],
        "d34": float(result.D[2, 3]),
        "residuals_px": result.residuals_px,
        "residual_rms_px": float(np.sqrt(np.mean(np.square(result.residuals_px)))),
        "camera_model": "rendered",
        "sensor_noise_std_gray": cfg.camera.sensor.noise_std_gray,
        "tag_size_m": cfg.robot.tag.size_m,
        # known only because this is a simulation: the estimate against the simulator's truth
        "simulation_check": truth,
    }
    write_calibration_file(path, doc)


def _cache_dir() -> Path:
    """Where procedure calibrations are kept: $CLHBVS_CACHE, else .clhbvs-cache/ here."""
    return Path(os.environ.get("CLHBVS_CACHE", ".clhbvs-cache")) / "calibrations"


def _lab_key(cfg: ExperimentConfig) -> str:
    """What a calibration depends on: the camera, the robot, the calibration settings, the
    start of the trajectory, the physics rate and the seed (the arm's offsets), and this
    version of clhbvs."""
    lab = {
        "camera": cfg.camera.model_dump(mode="json"),
        "robot": cfg.robot.model_dump(mode="json"),
        "calibration": cfg.calibration.model_dump(mode="json"),
        "start": cfg.trajectory.waypoints[0].model_dump(mode="json"),
        "physics_hz": cfg.physics_hz,
        "seed": cfg.seed,
        "clhbvs": __version__,
    }
    return hashlib.sha256(json.dumps(lab, sort_keys=True).encode()).hexdigest()[:16]


def procedure_calibration(cfg: ExperimentConfig, scene: Scene) -> np.ndarray:
    """D̂_r from `clhbvs calibrate`'s procedure run in this lab (rendered images with the
    configured sensor effects, K̂, joint noise and offsets), once per lab: cached by _lab_key."""
    path = _cache_dir() / f"{_lab_key(cfg)}.yaml"
    if path.is_file():
        return load_calibration(path)
    cal = cfg.calibration
    rng = np.random.default_rng([cal.seed, 31337])
    try:
        result = calibrate(cfg, cal.poses, rng, cal.method)
    except RuntimeError as exc:
        raise ConfigError(f"calibration.source: procedure: {exc}") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    write_calibration(path, result, cfg, result.errors_against(scene.D_true))
    return result.D
