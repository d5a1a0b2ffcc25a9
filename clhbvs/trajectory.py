"""The desired tag-pose trajectory (the desired plane ℵ_d) and the desired features it produces.

The pose of the tag frame in {B} is a C² function of time:
position  p(t) = minimum-jerk interpolation of the waypoints + Σ w_k(t)·excitation_k(t),
rotation  R(t) = exp([r(t)]×) R0,  r(t) likewise,
with w_k = sin³ over its interval [t0, t1] (zero with its first two derivatives at both ends) and
each excitation a sum of sinusoids, so that Q_e moves through genuinely 3-D positions inside the
learning window and interval excitation (Definition 1) can hold. Velocities are analytic.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Annotated, Literal, TypeVar

import numpy as np
from pydantic import Field, field_validator

from clhbvs.frames import (
    L_omega,
    left_jacobian,
    left_jacobian_many,
    matrix_to_rotvec,
    matvec_many,
    pow2,
    rotvec_to_matrix,
    rotvec_to_matrix_many,
)
from clhbvs.options import Degrees, NonNegFloat, Options, Position, StrictBool, Vec3


class Waypoint(Options):
    """A desired pose of Q_e and the tag at a time."""

    t_s: NonNegFloat = Field(description="time of the waypoint (s)")
    position_m: Position = Field(description="Q_e in {B} (m)")
    rotation_deg: Degrees = Field(
        [0.0, 0.0, 0.0], description="rotation vector applied to the nominal tag orientation (°)"
    )


class ExcitationConfig(Options):
    """Sinusoidal excitation added to the path on one interval (w = sin³ over it)."""

    from_s: NonNegFloat = Field(0.0, description="start of the interval (s)")
    until_s: NonNegFloat = Field(25.0, description="end of the interval (s)")
    position_amplitude_m: Position = Field(
        [0.0, 0.0, 0.0], description="amplitudes of the x, y, z sinusoids in {B} (m)"
    )
    rotation_amplitude_deg: Degrees = Field(
        [0.0, 0.0, 0.0], description="amplitudes of the three rotation sinusoids (°)"
    )
    frequency_hz: Vec3 = Field(
        [0.13, 0.21, 0.17], description="frequencies of the three sinusoids (Hz)"
    )


class TrajectoryConfig(Options):
    """The desired motion of Q_e and the tag, and the reference plane ℵ_r."""

    waypoints: Annotated[list[Waypoint], Field(min_length=1)] = Field(
        description="desired poses of Q_e in {B}, from t = 0 with increasing times"
    )
    excitation: ExcitationConfig | list[ExcitationConfig] = Field(
        ExcitationConfig(),
        description="sinusoidal 3-D excitation added on intervals (one or a list)",
    )
    reference: Waypoint | None = Field(
        None, description="pose of the reference plane ℵ_r (t_s ignored); default: first waypoint"
    )
    allow_leaving_view: StrictBool = Field(
        False, description="permit a desired trajectory that leaves the camera's view"
    )
    desired_through: Literal["reference", "truth"] = Field(
        "reference",
        description="desired features made through the calibrated D̂_r (reference, as a lab "
        "must) or the true camera (truth: the idealised study)",
    )
    check_reachability: StrictBool = Field(
        True, description="check by IK that the robot can follow the trajectory"
    )
    orientation_from: Literal["reference", "truth"] = Field(
        "reference",
        description="the nominal tag orientation, which the waypoints' rotations turn, faces "
        "the camera as calibrated (reference: D̂_r, what a lab can know) or the true camera "
        "(truth: the idealised study; runs made before this field)",
    )
    reference_image: Literal["measured", "exact"] = Field(
        "measured",
        description="the reference image p_ri: taken through the camera model with its noise "
        "(measured, as a lab takes it) or the exact projection (exact: the idealised study; "
        "runs made before this field)",
    )
    reference_frames: Annotated[int, Field(strict=True, ge=1, le=1000)] = Field(
        1,
        description="measured reference image: the mean feature pixels of this many frames of "
        "the static tag (the noise falls as 1/√n; 30 = one second of frames); 1: one frame",
    )

    @field_validator("waypoints")
    @classmethod
    def _increasing(cls, wps: list[Waypoint]) -> list[Waypoint]:
        ts = [w.t_s for w in wps]
        if ts[0] != 0.0 or any(b <= a for a, b in zip(ts, ts[1:])):
            raise ValueError(f"waypoint times must start at 0 and increase strictly, got {ts}")
        return wps

    @property
    def excitations(self) -> list[ExcitationConfig]:
        return self.excitation if isinstance(self.excitation, list) else [self.excitation]

    @property
    def reference_pose(self) -> Waypoint:
        return self.reference or self.waypoints[0]


T = TypeVar("T")


class Rows(Sequence[T]):
    """Per-instant objects made when asked for, from arrays of n rows: a run's reference keeps
    its numbers (≈ 300 bytes a tick), not an object and a small array per field for every tick
    (≈ 1.6 kB)."""

    def __init__(self, make: Callable[..., T], *arrays: np.ndarray):
        self.make, self.arrays = make, arrays

    def __len__(self) -> int:
        return len(self.arrays[0])

    def __getitem__(self, k):  # an int (a slice is not needed)
        return self.make(*(a[k] for a in self.arrays))


@dataclass(frozen=True)
class PoseSample:
    p: np.ndarray  # position of Q_e in {B} (3,)
    v: np.ndarray  # its velocity (3,)
    R: np.ndarray  # R_base_tag (3, 3)
    w: np.ndarray  # angular velocity in {B} (3,)


def _min_jerk(s: float) -> tuple[float, float]:
    """s ∈ [0, 1] → (10s³ − 15s⁴ + 6s⁵, its derivative)."""
    return s**3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2


@dataclass(frozen=True)
class Excitation:
    """w(t)·Σ sinusoids on [from_s, until_s], w = sin³(π (t − from_s)/(until_s − from_s))."""

    from_s: float
    until_s: float
    pos_amp: np.ndarray  # (3,) m
    rot_amp: np.ndarray  # (3,) rad
    freq: np.ndarray  # (3,) Hz: position axis i uses f_i, rotation axis i uses f_(i+1 mod 3)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, rotation vector, its rate) offsets at t."""
        if not (self.from_s < t < self.until_s):
            z = np.zeros(3)
            return z, z, z, z
        a = np.pi / (self.until_s - self.from_s)
        tau = t - self.from_s
        sn, cs = np.sin(a * tau), np.cos(a * tau)
        w, dw = sn**3, 3 * sn * sn * cs * a
        om = 2 * np.pi * np.asarray(self.freq, float)
        om_r = om[[1, 2, 0]]
        sp, dsp = np.sin(om * t), om * np.cos(om * t)
        sr, dsr = np.sin(om_r * t + 1.0), om_r * np.cos(om_r * t + 1.0)
        return (
            w * self.pos_amp * sp,
            self.pos_amp * (dw * sp + w * dsp),
            w * self.rot_amp * sr,
            self.rot_amp * (dw * sr + w * dsr),
        )

    def many(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """__call__ at each of t (n,), bit for bit: four (n, 3)."""
        out = np.zeros((4, len(t), 3))
        inside = (self.from_s < t) & (t < self.until_s)
        if not inside.any():
            return out[0], out[1], out[2], out[3]
        a = np.pi / (self.until_s - self.from_s)
        ti = t[inside]
        x = a * (ti - self.from_s)
        sn, cs = np.sin(x)[:, None], np.cos(x)[:, None]
        w, dw = np.power(sn, 3.0), 3 * sn * sn * cs * a
        om = 2 * np.pi * np.asarray(self.freq, float)
        om_r = om[[1, 2, 0]]
        ot, ort = om * ti[:, None], om_r * ti[:, None] + 1.0
        sp, dsp = np.sin(ot), om * np.cos(ot)
        sr, dsr = np.sin(ort), om_r * np.cos(ort)
        out[0, inside] = w * self.pos_amp * sp
        out[1, inside] = self.pos_amp * (dw * sp + w * dsp)
        out[2, inside] = w * self.rot_amp * sr
        out[3, inside] = self.rot_amp * (dw * sr + w * dsr)
        return out[0], out[1], out[2], out[3]


class TagTrajectory:
    def __init__(self, times, positions, rotvecs, R0, excitations: Sequence[Excitation] = ()):
        """times (M,), positions (M, 3), rotvecs (M, 3) [rad, applied on the left of R0]."""
        self.times = np.asarray(times, float)
        self.positions = np.asarray(positions, float)
        self.rotvecs = np.asarray(rotvecs, float)
        self.R0 = np.asarray(R0, float)
        self.excitations = list(excitations)

    def _waypoints(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        ts = self.times
        if t <= ts[0]:
            return self.positions[0], np.zeros(3), self.rotvecs[0], np.zeros(3)
        if t >= ts[-1]:
            return self.positions[-1], np.zeros(3), self.rotvecs[-1], np.zeros(3)
        k = int(np.searchsorted(ts, t, side="right") - 1)
        T = ts[k + 1] - ts[k]
        s, ds = _min_jerk((t - ts[k]) / T)
        dp = self.positions[k + 1] - self.positions[k]
        dr = self.rotvecs[k + 1] - self.rotvecs[k]
        return self.positions[k] + s * dp, ds / T * dp, self.rotvecs[k] + s * dr, ds / T * dr

    def sample(self, t: float) -> PoseSample:
        p, v, r, dr = self._waypoints(t)
        for exc in self.excitations:
            ep, ev, er, edr = exc(t)
            p, v, r, dr = p + ep, v + ev, r + er, dr + edr
        return PoseSample(p, v, rotvec_to_matrix(r) @ self.R0, left_jacobian(r) @ dr)

    def _waypoints_many(self, t: np.ndarray) -> np.ndarray:
        """_waypoints at each of t (n,), bit for bit: (4, n, 3) = p, v, r, ṙ."""
        ts, out = self.times, np.zeros((4, len(t), 3))
        first, last = t <= ts[0], t >= ts[-1]
        last &= ~first
        out[0, first], out[2, first] = self.positions[0], self.rotvecs[0]
        out[0, last], out[2, last] = self.positions[-1], self.rotvecs[-1]
        mid = ~(first | last)
        k = np.searchsorted(ts, t[mid], side="right") - 1
        T = ts[k + 1] - ts[k]
        x = (t[mid] - ts[k]) / T
        s, ds = np.power(x, 3.0) * (10 - 15 * x + 6 * x * x), 30 * x * x * pow2(1 - x)
        for i, values in ((0, self.positions), (2, self.rotvecs)):
            d = values[k + 1] - values[k]
            out[i, mid] = values[k] + s[:, None] * d
            out[i + 1, mid] = (ds / T)[:, None] * d
        return out

    def sample_many(self, t: np.ndarray | Sequence[float]) -> Rows[PoseSample]:
        """sample at each of t (n,), bit for bit, computed together."""
        t = np.asarray(t, float)
        p, v, r, dr = self._waypoints_many(t)
        for exc in self.excitations:
            ep, ev, er, edr = exc.many(t)
            p, v, r, dr = p + ep, v + ev, r + er, dr + edr
        R = rotvec_to_matrix_many(r) @ self.R0
        w = matvec_many(left_jacobian_many(r), dr)
        return Rows(PoseSample, p, v, R, w)


def excitation_of(x: ExcitationConfig) -> Excitation:
    return Excitation(
        x.from_s,
        x.until_s,
        np.asarray(x.position_amplitude_m),
        np.deg2rad(x.rotation_amplitude_deg),
        np.asarray(x.frequency_hz),
    )


def build_trajectory(tr: TrajectoryConfig, R0: np.ndarray) -> TagTrajectory:
    """The designed desired tag pose in {B} (Fig. 3); R0: the nominal tag orientation."""
    wps = tr.waypoints
    return TagTrajectory(
        times=[w.t_s for w in wps],
        positions=[w.position_m for w in wps],
        rotvecs=[np.deg2rad(w.rotation_deg) for w in wps],
        R0=R0,
        excitations=[excitation_of(x) for x in tr.excitations],
    )


@dataclass(frozen=True)
class DesiredFeatures:
    """Desired image features and their exact time derivatives at one instant."""

    p_d: np.ndarray  # (N, 2) desired pixels of the N points
    p_ed: np.ndarray  # (17) [u_d, v_d, −ln α_d] of Q_e
    pdot_ed: np.ndarray  # its exact derivative [u̇_d, v̇_d, ż_d / z_d]
    vartheta_d: np.ndarray  # (14) angle-axis of R̃_d = R_d R_rᵀ
    varthetadot_d: np.ndarray  # L_ω(ϑ_d) R_cam_base ω_d, exact
    alpha_d: float
    z_d: float


def desired_features(
    K: np.ndarray,
    D: np.ndarray,
    P_tag: np.ndarray,
    pose: PoseSample,
    R_cam_tag_ref: np.ndarray,
    z_ref: float,
) -> DesiredFeatures:
    """Project the desired tag pose through the true camera D (ℵ_d of (2), (5)).

    P_tag: (N, 3) tag points in the tag frame (P_tag[0] = 0 is Q_e); R_cam_tag_ref and z_ref:
    orientation and Q_e depth of the reference plane ℵ_r.
    """

    R_cb, t_cb = D[:, :3], D[:, 3]
    P_cam = (P_tag @ pose.R.T + pose.p) @ R_cb.T + t_cb  # (N, 3)
    uvw = P_cam @ K.T
    p_d = uvw[:, :2] / P_cam[:, 2:3]
    X, Xdot = P_cam[0], R_cb @ pose.v
    z, zdot = X[2], Xdot[2]
    pdot = (K @ Xdot - np.array([p_d[0, 0], p_d[0, 1], 1.0]) * zdot) / z
    R_tilde_d = R_cb @ pose.R @ R_cam_tag_ref.T
    vartheta_d = matrix_to_rotvec(R_tilde_d)
    return DesiredFeatures(
        p_d=p_d,
        p_ed=np.array([p_d[0, 0], p_d[0, 1], np.log(z / z_ref)]),
        pdot_ed=np.array([pdot[0], pdot[1], zdot / z]),
        vartheta_d=vartheta_d,
        varthetadot_d=L_omega(vartheta_d) @ (R_cb @ pose.w),
        alpha_d=z_ref / z,
        z_d=float(z),
    )


def desired_features_many(
    K: np.ndarray,
    D: np.ndarray,
    P_tag: np.ndarray,
    poses: Sequence[PoseSample],
    R_cam_tag_ref: np.ndarray,
    z_ref: float,
) -> Rows[DesiredFeatures]:
    """desired_features of each pose, bit for bit, computed together."""
    R_cb, t_cb = D[:, :3], D[:, 3]
    if isinstance(poses, Rows):
        p, v, R, w = poses.arrays
    else:
        p, v = np.array([s.p for s in poses]), np.array([s.v for s in poses])
        R, w = np.array([s.R for s in poses]), np.array([s.w for s in poses])
    P_cam = (P_tag @ R.transpose(0, 2, 1) + p[:, None, :]) @ R_cb.T + t_cb  # (n, N, 3)
    p_d = (P_cam @ K.T)[:, :, :2] / P_cam[:, :, 2:3]
    Xdot = matvec_many(R_cb, v)
    z, zdot = P_cam[:, 0, 2], Xdot[:, 2]
    h = np.stack([p_d[:, 0, 0], p_d[:, 0, 1], np.ones(len(z))], axis=1)
    pdot = (matvec_many(K, Xdot) - h * zdot[:, None]) / z[:, None]
    vartheta = np.array([matrix_to_rotvec(M) for M in (R_cb @ R) @ R_cam_tag_ref.T])
    L = np.array([L_omega(x) for x in vartheta])
    varthetadot = matvec_many(L, matvec_many(R_cb, w))
    p_ed = np.stack([p_d[:, 0, 0], p_d[:, 0, 1], np.log(z / z_ref)], axis=1)
    pdot_ed = np.stack([pdot[:, 0], pdot[:, 1], zdot / z], axis=1)
    return Rows(_desired, p_d, p_ed, pdot_ed, vartheta, varthetadot, z_ref / z, z)


def _desired(p_d, p_ed, pdot_ed, vartheta_d, varthetadot_d, alpha_d, z_d) -> DesiredFeatures:
    return DesiredFeatures(p_d, p_ed, pdot_ed, vartheta_d, varthetadot_d, alpha_d, float(z_d))
