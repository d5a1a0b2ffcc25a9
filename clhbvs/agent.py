"""The controller side of the loop: what runs on the lab's computer. It knows only ``lab.Lab``
(K̂, D̂_r, θ̂(0), the nominal arm and tag, the planned trajectory, the measured reference image)
and is given a ``plant.Reading`` per tick; it answers with q̇_c.

Per measured tick: undistort the pixels with K̂'s lens model, measure (R̃, α) from the
homography (1)–(5), the law (24)–(25) → q̇_c, one step of the estimator (34) on the data its
kind declares, the change detector; per lost tick the target-lost policy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from clhbvs.camera import (
    D_from_theta,
    Phi,
    homogeneous,
    prediction_error,
    project,
    theta_from_D,
)
from clhbvs.change import ChangeDetector
from clhbvs.control import ControllerConfig, Gains, hbvs_law
from clhbvs.estimators import Data, QeRegressor, Tick, WindowedEstimator
from clhbvs.feature_filter import FeatureFilter
from clhbvs.kinematics import KinematicModel, Kinematics
from clhbvs.lab import Lab
from clhbvs.measurement import DegenerateMeasurement, HomographyMeasurer, extended_errors
from clhbvs.nuisance import sensor_rows
from clhbvs.observation import Reading
from clhbvs.supervision import (
    COND_WARN,
    DivergenceGuard,
    EventTuple,
    FaultLog,
    TargetLostConfig,
    TargetLostPolicy,
)
from clhbvs.trajectory import DesiredFeatures, Rows, desired_features_many


@dataclass
class Action:
    """The controller's answer to one tick."""

    qd_c: np.ndarray  # (7,) the command held until the next tick
    xi: np.ndarray  # (11,) ξ of (32) this tick
    visible: bool  # a measurement was made
    events: list[EventTuple] = field(default_factory=list)  # in the order they happened
    ended: tuple[str, str] | None = None  # (status, reason) when the run must stop


class Agent:
    """The HBVS controller (25) and the estimator on the lab's knowledge (``reset`` once, then
    ``act`` per control tick, ``close`` at the end)."""

    def __init__(
        self,
        lab: Lab,
        controller: ControllerConfig,
        target_lost: TargetLostConfig,
        estimator: WindowedEstimator,
        arm: KinematicModel,
        change_detection: bool,
        change_threshold: float,
        dt: float,
        n_ticks: int,
    ):
        self.lab, self.dt = lab, dt
        self.gains = Gains.of(controller)
        self.centering = controller.joint_centering_rad_s  # rad/s; 0: the paper's law
        self.est = estimator
        self.change_detection = change_detection
        self.detector = ChangeDetector(dt, threshold=change_threshold)
        self.lost = TargetLostPolicy(target_lost, dt)
        # the desired trajectory is a known function of time: generated ahead of the loop, as a
        # real-time reference generator would, every tick at once (the same bits as one by one)
        self.reference = lab.trajectory.sample_many([k * dt for k in range(n_ticks)])
        self.desired: Rows[DesiredFeatures] = desired_features_many(
            lab.K, lab.D_desired, lab.P_tag, self.reference, lab.R_cam_tag_ref, lab.z_ref
        )
        self.arm = arm  # the nominal arm (lab.T_hand_tag), in a client of its own
        tau = controller.feature_filter_s
        self.features = FeatureFilter(tau, dt) if tau > 0 else None
        self.features_from = controller.feature_filter_from

    def reset(self) -> None:
        lab = self.lab
        self.measurer = HomographyMeasurer(lab.K, lab.p_ref)
        self.measurer.n_r = lab.n_r
        self.events: list[EventTuple] = []
        self.faults = FaultLog(self.events)
        self.diverged = DivergenceGuard(lab.theta0)
        self.theta_ref, self.d34_ref = theta_from_D(lab.D_ref), float(lab.D_ref[2, 3])
        self.last: dict | None = None  # the last valid measurement, logged while lost
        self.qd_c = np.zeros(7)

    def close(self) -> None:
        self.arm.close()

    def camera_estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """(R_base_cam, camera centre in {B}) where θ̂ puts the camera (its rotation block as
        estimated, not projected)."""
        D_est = D_from_theta(self.est.theta_hat, self.est.d34)
        return D_est[:, :3], D_est[:, 3]

    def act(self, k: int, reading: Reading) -> Action:
        """One control tick: (25) → q̇_c and one step of (34), or the target-lost policy."""
        t = reading.t
        self.events = self.faults.events = []
        arm = self.arm
        kin = arm.kinematics(reading.q)  # the controller's kinematics, from its reading
        kin_image = kin if reading.q_image is None else arm.kinematics(reading.q_image)
        obs = reading.observation
        pix = None if obs.pixels is None else self.lab.intrinsics.to_controller(obs.pixels)
        meas, reason = None, obs.reason
        law_pix, measurer = self._law_features(pix, reading, kin, kin_image)
        if law_pix is not None:
            try:
                meas = measurer.measure(law_pix)
            except DegenerateMeasurement as exc:
                pix, reason = None, str(exc)
        if meas is None:
            return self._hold(t, reading.q, reason)
        try:
            return self._servo(k, t, reading, kin, kin_image, pix, law_pix, meas)
        except (np.linalg.LinAlgError, FloatingPointError) as exc:
            why = f"numerical failure at t = {t:.3f} s ({type(exc).__name__}: {exc})"
            self.events.append((t, "estimate_diverged", why))
            return Action(self.qd_c, self.est.xi(), True, self.events, ("failed", why))

    def _law_features(self, pix, reading: Reading, kin: Kinematics, kin_image: Kinematics):
        """(pixels, measurer) the law is given: the measured pixels and the measured reference
        image, or (controller.feature_filter_s: once the learning window froze, or from the
        start) the filtered pixels (feature_filter.py) and the reference image predicted
        through the learnt model from the planned reference pose — the measured one's noise
        (σ/√n) would bias R̃ and α for the whole run. The residual is filtered from the first
        measured tick. The learnt model: K̂, D̂ and the nominal arm and tag, or what the
        estimator learnt beyond D (``learnt_camera``)."""
        f = self.features
        if pix is None or f is None:
            return pix, self.measurer
        lab, model = self.lab, self.est.learnt_camera()
        if model is None:
            D_hat = D_from_theta(self.est.theta_hat, self.est.d34)
            K = lab.K

            def predict(X):
                return project(K, D_hat, X)[0]

            X_image, X_now = kin_image.corners(lab.P_tag), kin.corners(lab.P_tag)
        else:
            predict = model.controller_pixels
            q_image = reading.q if reading.q_image is None else reading.q_image
            raw = reading.observation.pixels
            rows = sensor_rows((pix if raw is None else raw)[:, 1], lab.height)  # the raw rows
            X_image = model.corners_seen(q_image[:7], reading.qd[:7], reading.t, rows)
            X_now = model.corners_now(reading.q[:7])
        filtered = f.update(pix, predict, X_image, X_now)
        if self.features_from != "start" and self.est.window.t_frozen is None:
            return pix, self.measurer
        measurer = HomographyMeasurer(lab.K, predict(lab.P_ref_base))
        measurer.n_r = lab.n_r
        return filtered, measurer

    def _servo(
        self, k, t, reading: Reading, kin: Kinematics, kin_image: Kinematics, pix, law_pix, meas
    ):
        """A measured tick: (25) → q̇_c, one step of (34) on the measured pixels ``pix``, the
        change detector; the law on ``law_pix`` (the measured or the filtered features)."""
        est, K, des, q9, arm = self.est, self.lab.K, self.desired[k], reading.q, self.arm
        theta_hat, d34 = est.theta_hat, est.d34  # before this tick's update
        if self.lost.t_lost is not None:
            self.events.append((t, "target_reacquired", f"lost for {t - self.lost.t_lost:.3f} s"))
        self.lost.seen(t, q9[:7])
        psi = arm.centering(q9, self.centering) if self.centering > 0 else None
        e_v, e_w = extended_errors(law_pix[0], meas.alpha, meas.vartheta, des.p_ed, des.vartheta_d)
        law = hbvs_law(
            K, D_from_theta(theta_hat, d34), self.gains, law_pix[0], kin.bx, kin.J_v, kin.J_w,
            e_v, e_w, meas.vartheta, des.pdot_ed, des.varthetadot_d, psi,
        )  # fmt: skip
        self.qd_c = arm.limit_command(q9, law.qdot_c)
        self.faults.update(t, "joint_limit", arm.at_limit(q9))
        cond = f"cond(Ĵ_p) = {law.cond:.3g}"
        self.faults.update(t, "ill_conditioned_jacobian", law.cond > COND_WARN, cond)
        qd7 = reading.qd[:7]
        q_image = (q9 if reading.q_image is None else reading.q_image)[:7]
        tick = Tick(
            t, pix, K, self.lab.P_tag, kin, kin_image, qd7, e_v, law, est.d34, q_image,
            self.lab.T_hand_tag, self.lab.height, reading.observation.pixels,
            self.lab.intrinsics.dist,
        )  # fmt: skip
        data = Data.provide(est.data, tick)
        xi = est.step(t, data)
        if self.diverged(est.theta_hat):
            norm = np.linalg.norm(est.theta_hat)
            why = (
                f"the estimate diverged at t = {t:.3f} s (‖θ̂‖ = {norm:.3g}); "
                "stopped by the divergence guard"
            )
            self.events.append((t, "estimate_diverged", why))
            return Action(self.qd_c, xi, True, self.events, ("failed", why))
        p_h, bx_image = homogeneous(pix[0]), kin_image.bx
        # Φ(p, bx) of this tick's image is the estimator's data when it reads Q_e's regressor
        Phi_pb = data[QeRegressor].Phi if QeRegressor in est.data else Phi(K, p_h, bx_image)
        eps = prediction_error(K, p_h, bx_image, theta_hat, d34, Phi_pb)
        if self.change_detection and self.detector.update(t, est.window.t_frozen, float(eps @ eps)):
            why = f"‖ε_p‖² rose {self.detector.ratio:.1f}× above its level after convergence"
            est.restart_learning(t, why)
            self.detector.reset()
        self.last = {
            "p": pix.reshape(-1).tolist(),
            "e_v": e_v.tolist(),
            "e_w": e_w.tolist(),
            "vartheta": meas.vartheta.tolist(),
            "alpha": meas.alpha,
            "z_hat": law.z_hat,
            "jp_cond": law.cond,
            "eps_p": eps.tolist(),
            "eps_p_ref": prediction_error(
                K, p_h, bx_image, self.theta_ref, self.d34_ref, Phi_pb
            ).tolist(),
        }
        return Action(self.qd_c, xi, True, self.events)

    def _hold(self, t: float, q9: np.ndarray, reason: str) -> Action:
        """A tick without a measurement: the target-lost policy; the estimator pauses."""
        if self.lost.t_lost is None:
            self.events.append((t, "target_lost", reason))
        if self.last is None:
            why = f"the target is not seen at the start ({reason})"
            return Action(self.qd_c, self.est.xi(), False, self.events, ("failed", why))
        self.qd_c = self.arm.limit_command(q9, self.lost.command(t, q9[:7]))
        return Action(self.qd_c, self.est.xi(), False, self.events)
