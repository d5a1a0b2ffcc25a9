"""The calibration solver: from what the lab knows (K̂ and its lens estimate, the tag's nominal
size) and what it observed (the tag's corners in each image, the hand pose its kinematic model
computes from each joint reading) to D̂_r — the corners undistorted with the lab's lens
estimate, the tag's pose by PnP (IPPE_SQUARE), OpenCV's robot-world/hand-eye solution, then a
bundle adjustment of both unknown transforms on the corner reprojection error (what ViSP's
calibration does after its closed-form start).

With the tag on the hand and the camera fixed: T_cam_tag,i = T_cam_base · T_base_hand,i ·
T_hand_tag, i.e. OpenCV's A_i X = Z B_i with A_i = T_cam_tag,i ("world2cam"), B_i =
T_base_hand,i ("base2gripper"), Z = T_cam_base ("gripper2cam") and X = T_tag_hand.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from clhbvs.camera import camera_centre, project
from clhbvs.frames import matrix_to_rotvec, rotvec_to_matrix
from clhbvs.lab import Intrinsics

# calibration.method → OpenCV's robot-world/hand-eye method (OpenCV is imported when solving);
# "visp" is ViSP 3.5's calibration instead (visp_solver.py, chosen in procedure.py)
METHODS = {"shah": "CALIB_ROBOT_WORLD_HAND_EYE_SHAH", "li": "CALIB_ROBOT_WORLD_HAND_EYE_LI"}


def opencv_method(method: str) -> str:
    """calibration.method as one of OpenCV's (shah where it names ViSP's)."""
    return method if method in METHODS else "shah"


@dataclass
class Observations:
    """What the procedure saw, pose by pose: the tag's pose from its image (A), the hand pose
    from the joint reading (B), the tag's four corners (Q_1..Q_4, pixels), the reading itself."""

    A_R: list[np.ndarray] = field(default_factory=list)
    A_t: list[np.ndarray] = field(default_factory=list)
    B_R: list[np.ndarray] = field(default_factory=list)
    B_t: list[np.ndarray] = field(default_factory=list)
    pixels: list[np.ndarray] = field(default_factory=list)
    q_read: list[np.ndarray] = field(default_factory=list)  # (7,) the joint readings

    def __len__(self) -> int:
        return len(self.A_R)


@dataclass
class CalibrationResult:
    D: np.ndarray  # estimated [R_cam_base, t_cam_base]
    T_hand_tag: np.ndarray
    residuals_px: list[float]  # per pose: RMS reprojection of the 4 corners
    n_poses: int
    method: str

    def errors_against(self, D_true: np.ndarray) -> dict:
        """The estimate against a known camera (the simulator's truth, for the report)."""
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


def tag_pose(intr: Intrinsics, size: float, pixels: np.ndarray):
    """(R_cam_tag, t_cam_tag) of the tag frame (origin Q_1) from its four corners' raw pixels
    (undistorted with the lab's lens estimate), or None when PnP fails."""
    import cv2

    corners = intr.to_controller(pixels)[[3, 2, 1, 0]]  # Q4, Q3, Q2, Q1 = TL, TR, BR, BL
    ok, rvec, tvec = cv2.solvePnP(
        _object_points(size), corners, intr.K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE
    )
    if not ok:
        return None
    R_ct = cv2.Rodrigues(rvec)[0]
    # the tag frame's origin is Q_1 = (−s/2, −s/2) of the centred PnP frame
    return R_ct, tvec.reshape(3) + R_ct @ np.array([-size / 2, -size / 2, 0.0])


def solve(intr: Intrinsics, P_tag: np.ndarray, obs: Observations, method: str) -> CalibrationResult:
    """D̂_r and T̂_hand_tag from the observations (≥ 3 poses), K̂ with its lens estimate and the
    nominal tag points."""
    import cv2

    K = intr.K
    pixels = [intr.to_controller(p) for p in obs.pixels]

    if len(obs) < 3:
        raise RuntimeError(f"only {len(obs)} usable calibration poses (need ≥ 3)")
    col = (
        [np.asarray(t, float).reshape(3, 1) for t in obs.A_t],
        [np.asarray(t, float).reshape(3, 1) for t in obs.B_t],
    )
    R_tag_hand, t_tag_hand, R_cb, t_cb = cv2.calibrateRobotWorldHandEye(
        obs.A_R, col[0], obs.B_R, col[1], method=getattr(cv2, METHODS[method])
    )
    D = np.hstack([R_cb, t_cb.reshape(3, 1)])
    T_tag_hand = np.eye(4)
    T_tag_hand[:3, :3], T_tag_hand[:3, 3] = R_tag_hand, t_tag_hand.reshape(3)
    T_hand_tag = np.linalg.inv(T_tag_hand)
    D, T_hand_tag = _refine(K, P_tag, obs, pixels, D, T_hand_tag)
    residuals = reprojection_rms(K, P_tag, obs, pixels, D, T_hand_tag)
    how = f"opencv-robot-world-hand-eye-{method}+reprojection-refinement"
    return CalibrationResult(D, T_hand_tag, residuals, len(obs), how)


def reprojection_rms(K, P_tag, obs: Observations, pixels, D, T_hand_tag) -> list[float]:
    """Per pose: the RMS reprojection error of the four corners (px)."""
    return [
        float(np.sqrt(np.mean(r.reshape(-1, 2) ** 2)))
        for r in _reprojection(K, P_tag, obs, pixels, D, T_hand_tag)
    ]


def _reprojection(K, P_tag, obs: Observations, pixels, D, T_hand_tag) -> list[np.ndarray]:
    out = []
    for Rb, tb, pix in zip(obs.B_R, obs.B_t, pixels):
        R_bt = Rb @ T_hand_tag[:3, :3]
        p_bt = Rb @ T_hand_tag[:3, 3] + tb
        pred, _ = project(K, D, p_bt + P_tag @ R_bt.T)
        out.append((pred - pix).reshape(-1))
    return out


def _refine(K, P_tag, obs: Observations, pixels, D0, T0):
    """Bundle adjustment of both unknown transforms on the corner reprojection error,
    Levenberg–Marquardt."""
    from scipy.optimize import least_squares

    def unpack(x):
        D = np.hstack([rotvec_to_matrix(x[0:3]), x[3:6, None]])
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = rotvec_to_matrix(x[6:9]), x[9:12]
        return D, T

    x0 = np.concatenate(
        [matrix_to_rotvec(D0[:, :3]), D0[:, 3], matrix_to_rotvec(T0[:3, :3]), T0[:3, 3]]
    )
    sol = least_squares(
        lambda x: np.concatenate(_reprojection(K, P_tag, obs, pixels, *unpack(x))),
        x0,
        method="lm",
    )
    return unpack(sol.x)
