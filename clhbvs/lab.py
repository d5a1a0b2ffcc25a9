"""What a lab knows — the controller's, the estimators', the design's and the calibration
solver's only source of facts about the set-up — and how the simulated lab came to know it.

``Lab`` holds estimates, never the simulator's truth: K̂ and its lens model, the calibrated
D̂_r, θ̂(0), the d34 prior, the nominal tag and its mount, the planned trajectory (its nominal
orientation faces D̂_r), the reference image as the camera measured it, n_r. The simulator's
truth is ``world.World``; the two meet only in the simulated plant and in the logs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from clhbvs.camera import undistort
from clhbvs.options import NonNegFloat, Options, StrictBool
from clhbvs.rundir import file_digest
from clhbvs.streams import stream
from clhbvs.trajectory import TagTrajectory


class CalibrationConfig(Options):
    """Where the lab's calibrated D̂_r and K̂ come from (its ViSP-style calibration)."""

    @model_validator(mode="before")
    @classmethod
    def _resolve_file(cls, data: Any) -> Any:
        """A relative ``file`` becomes absolute (from the working directory, now) and its
        content hash is recorded, so that the config means the same file wherever it is
        read again (a baseline run later, from another folder)."""
        if not isinstance(data, dict) or not isinstance(data.get("file"), str):
            return data
        path = Path(data["file"]).expanduser()
        data = {**data, "file": str(path if path.is_absolute() else Path.cwd() / path)}
        if data.get("file_sha256") is None and Path(data["file"]).is_file():
            data["file_sha256"] = file_digest(data["file"])
        return data

    rotation_error_deg: NonNegFloat = Field(
        1.0, description="perturbation: rotation error of D̂_r (°), direction seeded"
    )
    translation_error_m: NonNegFloat = Field(
        0.02, description="perturbation: translation error of D̂_r (m), direction seeded"
    )
    seed: Annotated[int, Field(strict=True, ge=0)] = Field(
        0,
        description="seed of the lab's calibrations: the perturbation, the intrinsics' errors "
        "and the procedure's poses and images",
    )
    file: str | None = Field(
        None,
        description="a calibration.yaml from `clhbvs calibrate`, used instead of the "
        "perturbation (relative paths from the working directory, stored resolved)",
    )
    file_sha256: str | None = Field(
        None, description="sha256 of that file, filled in on load: a changed file is refused"
    )
    source: Literal["perturbation", "procedure"] = Field(
        "perturbation",
        description="without a file: perturbation (above) or procedure (`clhbvs calibrate`'s "
        "procedure run in this lab — rendered images with the camera's sensor effects, K̂, the "
        "arm's joint noise and offsets — cached per lab)",
    )
    poses: Annotated[int, Field(strict=True, ge=3, le=200)] = Field(
        15, description="procedure: robot poses M of the calibration"
    )
    method: Literal["shah", "li", "visp"] = Field(
        "shah",
        description="procedure: OpenCV's robot-world/hand-eye method (shah or li), or visp: "
        "ViSP 3.5's vpPose and vpHandEyeCalibration instead (`make visp`)",
    )
    undistort: StrictBool = Field(
        True,
        description="procedure: undistort the detected corners with the lab's lens estimate "
        "before PnP and the refinement; false: the raw pixels as a pinhole's (biased where the "
        "lens is not negligible)",
    )
    joint_noise_std_deg: NonNegFloat = Field(
        0.0,
        description="procedure: error of the joint readings used for its robot poses (encoder "
        "and kinematic-model error, what limits a lab calibration), degrees, seeded",
    )
    focal_error_rel: NonNegFloat = Field(
        0.0, description="K̂: fx, fy off by ± this fraction (signs seeded)"
    )
    principal_point_error_px: NonNegFloat = Field(
        0.0, description="K̂: principal point moved by this distance (px), direction seeded"
    )
    distortion_error_rel: NonNegFloat = Field(
        0.0,
        description="every distortion coefficient of the controller's lens model off by ± this "
        "fraction (signs seeded)",
    )


@dataclass(frozen=True)
class Intrinsics:
    """The lab's camera model: K̂ and its lens estimate (Brown–Conrady, OpenCV's order)."""

    K: np.ndarray  # (3, 3)
    dist: tuple[float, ...]

    @classmethod
    def drawn(cls, cal: CalibrationConfig, K, dist) -> Intrinsics:
        """The lab's intrinsic calibration, simulated as the camera's K and lens ``dist`` off
        by ``cal``'s errors, with seeded signs and direction."""
        K = np.array(K, float)
        rng = stream("intrinsics_error", cal.seed)
        s_fx, s_fy = rng.choice([-1.0, 1.0], 2)
        phi = rng.uniform(0.0, 2.0 * np.pi)
        K_hat = K.copy()
        K_hat[0, 0] *= 1.0 + s_fx * cal.focal_error_rel
        K_hat[1, 1] *= 1.0 + s_fy * cal.focal_error_rel
        K_hat[0, 2] += cal.principal_point_error_px * np.cos(phi)
        K_hat[1, 2] += cal.principal_point_error_px * np.sin(phi)
        signs = rng.choice([-1.0, 1.0], 5)
        est = [d * (1.0 + s * cal.distortion_error_rel) for d, s in zip(dist, signs)]
        return cls(K_hat, tuple(est))

    @property
    def undistorts(self) -> bool:
        return any(self.dist)

    def to_controller(self, pix_raw: np.ndarray) -> np.ndarray:
        """Raw pixels (N, 2) → the controller's undistorted pixels (K̂'s pinhole frame)."""
        return undistort(self.K, self.dist, pix_raw) if self.undistorts else pix_raw


@dataclass(frozen=True)
class Lab:
    """Everything the controller side knows before the loop starts."""

    intrinsics: Intrinsics  # K̂, lens estimate
    width: int  # image size (px)
    height: int
    D_ref: np.ndarray  # calibrated reference D̂_r (3, 4)
    D_desired: np.ndarray  # the extrinsics the desired image trajectory is made through
    d34: float  # the d34 prior the law starts with
    theta0: np.ndarray  # θ̂(0) (11,)
    P_tag: np.ndarray  # (4, 3) the tag's points in its frame, nominal
    T_hand_tag: np.ndarray  # (4, 4) the tag's mount on the hand, nominal
    trajectory: TagTrajectory  # the planned desired tag pose in {B} (Fig. 3)
    R_base_tag_ref: np.ndarray  # orientation of ℵ_r (the reference tag pose) in {B}
    R_cam_tag_ref: np.ndarray  # orientation of ℵ_r in {C}, as seen through D_desired
    z_ref: float  # depth of Q_r1 through D_desired
    p_ref: np.ndarray  # (4, 2) the reference image p_ri as measured, controller's pixels
    P_ref_base: np.ndarray  # (4, 3) the reference corners in {B}: planned pose, nominal tag
    n_r: np.ndarray  # reference-plane normal inferred from the desired image trajectory
    # idealisations the config asked for, each a piece of the truth handed to the lab
    # (trajectory.desired_through: truth, estimator.d34: truth, …); () in a real lab
    oracles: tuple[str, ...] = ()

    @property
    def K(self) -> np.ndarray:
        return self.intrinsics.K
