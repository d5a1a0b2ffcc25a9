"""The lab before anything is calibrated or designed: the true camera (placement, pinhole,
lens), what the controller is given of the intrinsics (K̂ and its distortion estimate), and
the tag on the hand. Set-up and the calibration procedure both start from it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from clhbvs.camera import Lens, look_at_extrinsics
from clhbvs.config import ConfigError, ExperimentConfig
from clhbvs.robot import tag_mount


@dataclass(frozen=True)
class Scene:
    K: np.ndarray  # the intrinsics the controller uses: the calibrated K̂
    K_true: np.ndarray  # the camera's own (camera.K)
    lens: Lens  # raw image ↔ the controller's undistorted pixels
    D_true: np.ndarray  # [R_cam_base, t_cam_base] of the true camera
    P_tag: np.ndarray  # (4, 3) the tag's points in the tag frame
    T_hand_tag: np.ndarray  # (4, 4) the tag's mounting on the hand


def calibrated_intrinsics(cfg: ExperimentConfig) -> tuple[np.ndarray, list[float]]:
    """(K̂, distortion estimate): camera.K and camera.distortion off by the calibration's
    intrinsic errors, with seeded signs and direction (sizes as configured)."""
    cal, K = cfg.calibration, np.array(cfg.camera.K, float)
    rng = np.random.default_rng([cal.seed, 104729])
    s_fx, s_fy = rng.choice([-1.0, 1.0], 2)
    phi = rng.uniform(0.0, 2.0 * np.pi)
    K_hat = K.copy()
    K_hat[0, 0] *= 1.0 + s_fx * cal.focal_error_rel
    K_hat[1, 1] *= 1.0 + s_fy * cal.focal_error_rel
    K_hat[0, 2] += cal.principal_point_error_px * np.cos(phi)
    K_hat[1, 2] += cal.principal_point_error_px * np.sin(phi)
    signs = rng.choice([-1.0, 1.0], 5)
    dist = [d * (1.0 + s * cal.distortion_error_rel) for d, s in zip(cfg.camera.distortion, signs)]
    return K_hat, dist


def build_scene(cfg: ExperimentConfig) -> Scene:
    K_true = np.array(cfg.camera.K)
    K, dist_hat = calibrated_intrinsics(cfg)
    try:
        D_true = look_at_extrinsics(cfg.camera.position_m, cfg.camera.look_at_m)
    except ValueError as exc:
        raise ConfigError(f"camera: {exc}") from None
    T_hand_tag, P_tag = tag_mount(cfg.robot.tag.size_m, cfg.robot.tag.center_in_hand_m)
    lens = Lens(K_true, cfg.camera.distortion, K, dist_hat)
    return Scene(K, K_true, lens, D_true, P_tag, T_hand_tag)
