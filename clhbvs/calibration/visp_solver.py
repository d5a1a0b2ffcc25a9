"""ViSP's eye-to-hand calibration on the procedure's observations (calibration.method: visp):
the tag's pose in each image by vpPose, then vpHandEyeCalibration — the same poses, images,
K̂, lens estimate and nominal tag as ours (calibration/solve.py), through ViSP instead of
OpenCV's solvers and our bundle adjustment.

ViSP solves the eye-in-hand form rMe_i · eMc · cMo_i = rMo (constant). With the camera fixed
and the tag on the hand: T_hand_base,i · T_base_cam · T_cam_tag,i = T_hand_tag, so rMe_i is the
inverse of the hand pose B_i, cMo_i the tag's pose A_i, and ViSP's eMc is T_base_cam = D̂_r⁻¹.
"""

from __future__ import annotations

import numpy as np

from clhbvs.calibration.solve import CalibrationResult, Observations, reprojection_rms
from clhbvs.lab import Intrinsics


def homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, np.asarray(t, float).reshape(3)
    return T


def mean_transform(Ts: list[np.ndarray]) -> np.ndarray:
    """The rotation nearest the mean of the rotations (SVD) and the mean translation."""
    U, _, Vt = np.linalg.svd(sum(T[:3, :3] for T in Ts))
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return homogeneous(R, np.mean([T[:3, 3] for T in Ts], axis=0))


def solve_visp(intr: Intrinsics, P_tag: np.ndarray, obs: Observations) -> CalibrationResult:
    """D̂_r and T̂_hand_tag by ViSP 3.5 from the observations (≥ 3 poses)."""
    from clhbvs.visp import Visp

    if len(obs) < 3:
        raise RuntimeError(f"only {len(obs)} usable calibration poses (need ≥ 3)")
    pixels = [intr.to_controller(p) for p in obs.pixels]
    rMe = [np.linalg.inv(homogeneous(R, t)) for R, t in zip(obs.B_R, obs.B_t)]
    with Visp() as visp:
        version = visp.version()
        cMo = [visp.pose(intr.K, P_tag, pix)[0] for pix in pixels]
        eMc = visp.hand_eye(cMo, rMe)
    D = np.linalg.inv(eMc)[:3]
    T_hand_tag = mean_transform([a @ eMc @ c for a, c in zip(rMe, cMo)])
    residuals = reprojection_rms(intr.K, P_tag, obs, pixels, D, T_hand_tag)
    how = f"visp-{version}-vpPose+vpHandEyeCalibration"
    return CalibrationResult(D, T_hand_tag, residuals, len(obs), how)
