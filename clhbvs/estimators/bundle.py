"""Beyond the paper and its peers: kind ml that also learns what the lab calibrated offline —
the intrinsics (f_x, f_y, c_x, c_y), the lens's residual k1, k2, the offsets of joints 2–7, the
camera's clock offset and drift, a rolling shutter's readout time, the tag's mount (a shift and
a turn) and its size, the positions of the origins of joints 2–7 (the arm as built) — while
servoing.

φ = (w, t, ν): the pose D = [R t] (δR = exp([w]×) R) and the 40 nuisances ν of nuisance.py,
whose model and Jacobian it uses: a corner's raw pixel p = π_d(K̂ + δK, D, X(q + δq; links,
mount, size) + V (δt + β t + ρ r)), r its row from the image's middle, π_d the pinhole with the
lab's lens estimate, k1 and k2 moved by ν's (the lens is centred at the true c, which pixels
undistorted about ĉ do not show: nuisance.py). Gaussian priors on ν
(the lab's stated spreads, the ``bundle_prior_*`` options) make it a maximum a posteriori
estimate, and the nuisance bound's Bayesian form its limit.

Kind ml's ML pose runs first (planar PnP, then Levenberg–Marquardt with the nuisances at their
nominal values); at ``bundle_start_s`` a Gauss–Newton over the frames stored so far starts φ
and its information H = Σ JᵀJ/σ̂² + Λ; from then on every measured frame is one recursive
least-squares step in information form, H += J_kᵀJ_k/σ̂², φ += H⁻¹ J_kᵀ r_k/σ̂², linearised at
the current estimate: constant cost a tick (one kinematics, an 8 × 46 Jacobian, a 46 × 46
solve), and the stored frames are dropped. θ_ml of (34) is θ(D̂) of this estimate; the
stability argument of kind ml's holds unchanged (ξ = Ψ_e(θ̂ − θ_ml), θ_ml bounded and
converging).

Joint 1's offset is not learnt: no data tell it from a camera yaw (nuisance.py); nor are the
origins of joint 1 (a camera translation), the flange and the hand (the tag's mount shift).
The other link errors' unobservable directions (a shift along a joint's axis before or after
it) are held by their prior.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from clhbvs.arm_model import PandaKinematics
from clhbvs.camera import undistort
from clhbvs.estimators.base import QeRegressor, TagCorners, Tick
from clhbvs.estimators.ml import MLOptions, RigidML
from clhbvs.frames import rotvec_to_matrix
from clhbvs.nuisance import (
    BLOCKS,
    LINKS,
    Frames,
    block_slices,
    frames_of,
    lens,
    pixel_jacobian,
    sensor_rows,
)
from clhbvs.urdf import N_LINKS

NUISANCES = (
    *("intrinsics", "distortion", "joints", "clock", "mount", "tag_size"),
    *("drift", "readout", "links"),
)
N_NU = sum(BLOCKS[n] for n in NUISANCES)  # 40
LINKS_AT = sum(BLOCKS[n] for n in NUISANCES[:-1])  # ν's link errors: ν[22:40]
GN_ITERATIONS = 5  # the start's Gauss–Newton (from kind ml's pose, ν = 0)


@dataclass(frozen=True, slots=True)
class JointFrame:
    """The joint reading at the image (7,), the measured q̇ (7,), the nominal tag (its mount
    on the hand (4, 4) and its points (4, 3)), the tick's time, the corners' sensor rows (4,)
    from the middle, −½ … ½ (for the clock's drift and a rolling shutter), their raw pixels
    (4, 2) and the lab's lens estimate they are modelled with (Brown–Conrady, 5)."""

    q: np.ndarray
    qd: np.ndarray
    T_hand_tag: np.ndarray
    P_tag: np.ndarray
    t: float = 0.0
    rows: np.ndarray = field(default_factory=lambda: np.zeros(4))
    raw: np.ndarray = field(default_factory=lambda: np.zeros((4, 2)))
    dist: tuple[float, ...] = (0.0,) * 5

    @classmethod
    def provide(cls, tick: Tick) -> JointFrame:
        assert tick.q_image is not None and tick.T_hand_tag is not None
        q, qd = np.asarray(tick.q_image, float), np.asarray(tick.qd, float)
        raw = tick.pixels if tick.pixels_raw is None else np.asarray(tick.pixels_raw, float)
        rows = sensor_rows(raw[:, 1], tick.height)
        return cls(q, qd, tick.T_hand_tag, tick.P_tag, tick.t, rows, raw, tick.dist)


PosFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class BundleOptions(MLOptions):
    """estimator.kind bundle (beyond the paper): kind ml that learns the nuisances too."""

    kind: Literal["bundle"] = Field(  # type: ignore[assignment]
        "bundle", description="the estimator kind (estimators/: composite, fixed, gradient, ml)"
    )
    bundle_start_s: Annotated[float, Field(ge=1.0, le=100.0)] = Field(
        5.0, description="when the nuisances start being learnt (after kind ml's pose settled)"
    )
    bundle_prior_focal_rel: PosFloat = Field(
        0.003, description="prior spread of f_x, f_y, relative (the lab's K̂: 0.3 %)"
    )
    bundle_prior_principal_px: PosFloat = Field(
        1.06,
        description="prior spread of c_x and of c_y (px; the lab's K̂: 1.5 px in a random "
        "direction, 1.5/√2 per axis)",
    )
    bundle_prior_distortion: PosFloat = Field(
        0.005, description="prior spread of the residual k1, k2 (the lab's: 5 % of 0.1)"
    )
    bundle_prior_joint_rad: PosFloat = Field(
        2e-4, description="prior spread of the joint offsets (rad; encoder zeroing)"
    )
    bundle_prior_clock_s: PosFloat = Field(
        0.01, description="prior spread of the camera's clock offset (s)"
    )
    bundle_prior_mount_m: PosFloat = Field(
        5e-4, description="prior spread of the tag's mount shift per axis (m)"
    )
    bundle_prior_mount_deg: PosFloat = Field(
        0.3, description="prior spread of the tag's mount turn per axis (degrees)"
    )
    bundle_prior_size_m: PosFloat = Field(2e-4, description="prior spread of the tag's side (m)")
    bundle_prior_drift_ppm: PosFloat = Field(
        50.0, description="prior spread of the camera clock's rate error (ppm)"
    )
    bundle_prior_readout_s: PosFloat = Field(
        0.03, description="prior spread of a rolling shutter's readout time (s; 0 = global)"
    )
    bundle_prior_link_m: PosFloat = Field(
        2e-4,
        description="prior spread of each joint origin's position (m per axis, joints 2–7: the "
        "arm as built)",
    )

    @model_validator(mode="after")
    def _four_corners_and_d34(self) -> BundleOptions:
        if self.ml_points != "tag" or self.ml_d34 != "estimate":
            raise ValueError(
                "kind bundle learns from the four corners and estimates d34 with the pose: "
                f"ml_points must be tag (got {self.ml_points}), ml_d34 estimate (got {self.ml_d34})"
            )
        return self

    def prior_std(self, K: np.ndarray) -> np.ndarray:
        """(40,) the prior std of ν in nuisance.py's order."""
        f = self.bundle_prior_focal_rel * np.array([K[0, 0], K[1, 1]])
        return np.r_[
            f,
            np.full(2, self.bundle_prior_principal_px),
            np.full(2, self.bundle_prior_distortion),
            np.full(6, self.bundle_prior_joint_rad),
            self.bundle_prior_clock_s,
            np.full(3, self.bundle_prior_mount_m),
            np.full(3, np.deg2rad(self.bundle_prior_mount_deg)),
            self.bundle_prior_size_m,
            1e-6 * self.bundle_prior_drift_ppm,
            self.bundle_prior_readout_s,
            np.full(BLOCKS["links"], self.bundle_prior_link_m),
        ]

    def nuisance_prior(self, K: np.ndarray) -> dict[str, np.ndarray]:
        """prior_std per block (nuisance.py's names): the priors the bound of this kind's
        estimates counts (bound_metrics.bound_inputs)."""
        std = self.prior_std(K)
        return {name: std[at] for name, at in block_slices(NUISANCES).items()}


class BundleState:
    """φ = (R, t, ν) and the model of one or many frames at it (module docstring)."""

    def __init__(
        self, K: np.ndarray, D: np.ndarray, T_hand_tag: np.ndarray, P_tag: np.ndarray, dist=None
    ):
        self.K0, self.R, self.t = np.asarray(K, float), D[:, :3].copy(), D[:, 3].copy()
        self.dist0 = tuple(float(v) for v in (dist or (0.0,) * 5))  # the lab's lens estimate
        self.nu = np.zeros(N_NU)
        self.T0, self.side = np.asarray(T_hand_tag, float), float(np.linalg.norm(P_tag[1]))
        self.unit = np.asarray(P_tag, float) / self.side  # corners of the unit plate
        r_h = P_tag @ self.T0[:3, :3].T + self.T0[:3, 3]
        self.centre = r_h.mean(axis=0)  # the plate's centre in the hand frame (the turn's pivot)

    @property
    def D(self) -> np.ndarray:
        return np.c_[self.R, self.t]

    @property
    def K(self) -> np.ndarray:
        K = self.K0.copy()
        K[0, 0] += self.nu[0]
        K[1, 1] += self.nu[1]
        K[0, 2] += self.nu[2]
        K[1, 2] += self.nu[3]
        return K

    def mount(self) -> tuple[np.ndarray, np.ndarray]:
        """(T_hand_tag, P_tag) as estimated: the plate shifted, turned about its centre, and
        grown about it."""
        shift, turn, side = self.nu[13:16], self.nu[16:19], self.side + self.nu[19]
        R_ht = rotvec_to_matrix(turn) @ self.T0[:3, :3]
        P = side * self.unit
        corner0 = self.centre + shift + R_ht @ (P[0] - P.mean(axis=0))
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R_ht, corner0
        return T, P

    def _frames(self, q: np.ndarray, qd: np.ndarray) -> Frames:
        q = np.array(q, float)
        q[:, 1:7] += self.nu[6:12]
        T, P = self.mount()
        links = np.zeros((N_LINKS, 3))
        links[LINKS] = self.nu[LINKS_AT:].reshape(-1, 3)
        return frames_of(PandaKinematics(T, links), q, qd, P)

    def _seen(self, fr: Frames, t: np.ndarray, rows: np.ndarray) -> np.ndarray:
        dt = self.nu[12] + self.nu[20] * t[:, None] + self.nu[21] * rows  # (n, 4) time offsets
        return fr.corners + fr.velocities * dt[..., None]

    @property
    def dist(self) -> tuple[float, ...]:
        """The lens as learnt: the lab's estimate with k1, k2 moved by ν's."""
        k1, k2, p1, p2, k3 = self.dist0
        return (k1 + float(self.nu[4]), k2 + float(self.nu[5]), p1, p2, k3)

    def project(self, X: np.ndarray) -> np.ndarray:
        """Raw pixels (..., 2) of points X (..., 3) in {B} through D, K̂ + δK and the lens."""
        Xc = X @ self.R.T + self.t
        x, y = Xc[..., 0] / Xc[..., 2], Xc[..., 1] / Xc[..., 2]
        shape = x.shape
        xd, yd, _ = lens(x.reshape(-1), y.reshape(-1), self.dist)
        K = self.K
        u = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
        return np.stack([u, K[1, 1] * yd + K[1, 2]], -1).reshape(*shape, 2)

    def controller_pixels(self, X: np.ndarray) -> np.ndarray:
        """The pixels (N, 2) the controller would measure of points X (N, 3): the raw ones
        undistorted with the lab's K̂ and lens estimate, as the lab does."""
        raw = self.project(X)
        return undistort(self.K0, self.dist0, raw) if any(self.dist0) else raw

    def corners_seen(self, q, qd, t: float, rows) -> np.ndarray:
        """(4, 3) the corners in {B} where an image saw them: the joint reading q and q̇ (7,)
        paired with it at time t, the corners' sensor rows (4,) (joints, mount, size and the
        clock as learnt)."""
        fr = self._frames(np.asarray(q, float)[None], np.asarray(qd, float)[None])
        return self._seen(fr, np.array([t]), np.asarray(rows, float)[None])[0]

    def corners_now(self, q: np.ndarray) -> np.ndarray:
        """(4, 3) the corners in {B} at the joint reading q (7,) (joints, mount, size)."""
        return self._frames(np.asarray(q, float)[None], np.zeros((1, 7))).corners[0]

    def model(
        self, q: np.ndarray, qd: np.ndarray, t: np.ndarray, rows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(pixels (n, 4, 2), ∂p/∂φ (8n, 46)) of frames with joint readings q, q̇ (n, 7) at
        times t (n,), their corners on the sensor rows ``rows`` (n, 4)."""
        fr = self._frames(q, qd)
        X = self._seen(fr, t, rows)
        frames = replace(fr, corners=X, times=t, rows=rows)
        return self.project(X), pixel_jacobian(self.K, self.D, frames, NUISANCES, self.dist)

    def apply(self, delta: np.ndarray) -> None:
        self.R = rotvec_to_matrix(delta[:3]) @ self.R
        self.t = self.t + delta[3:6]
        self.nu = self.nu + delta[6:]


class Bundle(RigidML):
    """Kind ml, then the nuisances learnt with the pose (module docstring)."""

    data: ClassVar[tuple[type, ...]] = (QeRegressor, TagCorners, JointFrame)

    def __init__(self, cfg: BundleOptions, theta0, d34, dt):
        super().__init__(cfg, theta0, d34, dt)
        self.start_s, self.prior_cfg = cfg.bundle_start_s, cfg
        self.state: BundleState | None = None
        self.H: np.ndarray | None = None
        self.sigma2 = 1.0
        self._frames: list[JointFrame] = []  # and their pixels, until the start
        self._pixels: list[np.ndarray] = []

    @property
    def theta_ml(self) -> np.ndarray | None:
        if self.state is None:
            return super().theta_ml
        return self.state.D.reshape(-1)[:11].copy()

    def learnt_camera(self) -> BundleState | None:
        return self.state

    def learnt_nuisances(self) -> tuple[tuple[str, ...], np.ndarray] | None:
        return None if self.state is None else (NUISANCES, self.state.nu.copy())

    def restart_learning(self, t: float, why: str) -> None:
        super().restart_learning(t, why)
        self.state, self.H, self._frames, self._pixels = None, None, [], []

    def step(self, t: float, data) -> np.ndarray:
        c, j = data[TagCorners], data[JointFrame]
        if self.state is None:
            self._frames.append(j)
            self._pixels.append(j.raw)
            if t >= self.start_s - 1e-9 and self.fit.D is not None:
                self._start(t, c.K, j.T_hand_tag, j.P_tag, j.dist)
        else:
            self._update(j.raw, j)
        if self.state is not None:
            self.d34 = float(self.state.t[2])
            return super(RigidML, self).step(t, data)
        return super().step(t, data)

    def _start(self, t: float, K, T_hand_tag, P_tag, dist) -> None:
        """Gauss–Newton over the stored frames' raw pixels from kind ml's pose, ν = 0; then H."""
        assert self.fit.D is not None
        s = BundleState(K, self.fit.D, T_hand_tag, P_tag, dist)
        pixels = np.array(self._pixels)
        q, qd = np.array([f.q for f in self._frames]), np.array([f.qd for f in self._frames])
        times, rows = (
            np.array([f.t for f in self._frames]),
            np.array([f.rows for f in self._frames]),
        )
        lam = np.r_[np.zeros(6), 1.0 / self.prior_cfg.prior_std(K) ** 2]
        for k in range(GN_ITERATIONS):
            pix, J = s.model(q, qd, times, rows)
            r = (pixels - pix).reshape(-1)
            if k == 0:
                self.sigma2 = max(float(r @ r) / max(len(r) - 6, 1), 1e-12)
            H = J.T @ J / self.sigma2 + np.diag(lam)
            g = J.T @ r / self.sigma2 - lam * np.r_[np.zeros(6), s.nu]
            s.apply(np.linalg.solve(H, g))
        pix, J = s.model(q, qd, times, rows)
        r = (pixels - pix).reshape(-1)
        self.sigma2 = max(float(r @ r) / max(len(r) - 6 - N_NU, 1), 1e-12)
        self.H = J.T @ J / self.sigma2 + np.diag(lam)
        self.state, self._frames, self._pixels = s, [], []
        why = f"from {len(q)} frames, σ̂ = {np.sqrt(self.sigma2):.3g} px"
        self.events.append((t, "bundle_started", why))

    def _update(self, pixels, j: JointFrame) -> None:
        """One recursive least-squares step of this frame's raw pixels (information form)."""
        assert self.state is not None and self.H is not None
        pix, J = self.state.model(j.q[None], j.qd[None], np.array([j.t]), j.rows[None])
        r = (pixels - pix[0]).reshape(-1)
        self.H += J.T @ J / self.sigma2
        self.state.apply(np.linalg.solve(self.H, J.T @ r / self.sigma2))
