"""The one closed loop: clocks, rates and wiring. Owns no mathematics.

Physics at ``physics_hz``; the kinematic controller and the estimator at the camera rate with
zero-order hold of q̇_c; every control tick is written to the sink.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from clhbvs._pybullet import pb
from clhbvs.camera import (
    D_from_theta,
    Phi,
    look_at_extrinsics,
    prediction_error,
    project,
    theta_from_D,
    y,
)
from clhbvs.change import ChangeDetector
from clhbvs.config import ConfigError, ExperimentConfig
from clhbvs.control import Gains, Y1_times_qdot, Y2_times, hbvs_law
from clhbvs.errors import DegenerateMeasurement, HomographyMeasurer, extended_errors
from clhbvs.estimator import Estimator
from clhbvs.frames import matrix_to_quat_xyzw, project_to_so3, rotvec_to_matrix
from clhbvs.recording.sink import Sink
from clhbvs.robot import Panda, tag_mount
from clhbvs.sensing import (
    IdealCamera,
    Observation,
    RenderedCamera,
    encode_image,
    faces_camera,
    in_image,
)
from clhbvs.trajectory import Excitation, TagTrajectory, desired_features


@dataclass(frozen=True)
class Setup:
    """Everything fixed before the loop starts (derived from the config alone)."""

    K: np.ndarray
    D_true: np.ndarray
    D_ref: np.ndarray  # calibrated reference D̂_r
    d34_used: float
    theta0: np.ndarray
    P_tag: np.ndarray  # (4, 3) in the tag frame
    T_hand_tag: np.ndarray
    trajectory: TagTrajectory
    R_cam_tag_ref: np.ndarray
    z_ref: float
    p_ref: np.ndarray  # (4, 2) reference pixels p_ri
    n_r: np.ndarray  # reference-plane normal inferred from the desired image trajectory


LINK_TF_EVERY = 3  # robot link frames are logged at 10 Hz (for viewers); the rest every tick


def bumped_extrinsics(D: np.ndarray, rotation_deg, translation_m) -> np.ndarray:
    """D after the camera is rotated (rotation vector in {B}, about its centre) and moved."""
    R_base_cam = D[:, :3].T
    c = -R_base_cam @ D[:, 3] + np.asarray(translation_m, float)
    R_base_cam = rotvec_to_matrix(np.deg2rad(rotation_deg)) @ R_base_cam
    return np.hstack([R_base_cam.T, (-R_base_cam.T @ c)[:, None]])


def calibrated_reference(D_true: np.ndarray, rot_deg: float, trans_m: float, seed: int):
    """D̂_r: the true extrinsics perturbed by a seeded rotation and translation of given sizes."""
    rng = np.random.default_rng([seed, 7919])
    axis, direction = rng.normal(size=3), rng.normal(size=3)
    R = rotvec_to_matrix(axis / np.linalg.norm(axis) * np.deg2rad(rot_deg)) @ D_true[:, :3]
    t = D_true[:, 3] + direction / np.linalg.norm(direction) * trans_m
    return np.hstack([R, t[:, None]])


def build_setup(cfg: ExperimentConfig) -> Setup:
    K = np.array(cfg.camera.K)
    try:
        D_true = look_at_extrinsics(cfg.camera.position_m, cfg.camera.look_at_m)
    except ValueError as exc:
        raise ConfigError(f"camera: {exc}") from None
    cal = cfg.calibration
    if cal.file is not None:
        from clhbvs.calibration import load_calibration

        try:
            D_ref = load_calibration(cal.file)
        except ValueError as exc:
            raise ConfigError(f"calibration.file: {exc}") from None
    else:
        D_ref = calibrated_reference(
            D_true, cal.rotation_error_deg, cal.translation_error_m, cal.seed
        )
    est = cfg.estimator
    if est.d34 == "reference":
        d34 = float(D_ref[2, 3])
    elif est.d34 == "truth":
        d34 = float(D_true[2, 3])
    else:
        d34 = float(est.d34)
    d34 *= est.d34_scale
    theta0 = theta_from_D(D_ref) if est.kind == "fixed" else np.array(est.theta0)

    T_hand_tag, P_tag = tag_mount(cfg.robot.tag.size_m, cfg.robot.tag.center_in_hand_m)
    # nominal tag orientation: facing the camera, tag y = image up
    R0 = D_true[:, :3].T @ np.diag([1.0, -1.0, -1.0])
    tr = cfg.trajectory
    wps = tr.waypoints
    excs = tr.excitation if isinstance(tr.excitation, list) else [tr.excitation]
    traj = TagTrajectory(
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
    ref = tr.reference or wps[0]
    R_base_tag_ref = rotvec_to_matrix(np.deg2rad(ref.rotation_deg)) @ R0
    P_ref_base = np.asarray(ref.position_m) + P_tag @ R_base_tag_ref.T
    p_ref, z_all = project(K, D_true, P_ref_base)
    if not in_image(p_ref, z_all, cfg.camera.width_px, cfg.camera.height_px):
        raise ConfigError("trajectory.reference: the reference tag pose is not inside the image")
    R_cam_tag_ref = D_true[:, :3] @ R_base_tag_ref

    # the desired image trajectory must stay in view; it also tells n_r apart (no ground truth)
    measurer = HomographyMeasurer(K, p_ref)
    frames = []
    for t in np.linspace(0.0, cfg.duration_s, 61):
        s = traj.sample(float(t))
        pix, z = project(K, D_true, s.p + P_tag @ s.R.T)
        if in_image(pix, z, cfg.camera.width_px, cfg.camera.height_px) and faces_camera(
            D_true, s.p, s.R
        ):
            frames.append(pix)
        elif not tr.allow_leaving_view:
            raise ConfigError(
                f"trajectory: the desired tag leaves the camera's view at t = {t:.1f} s "
                "(set trajectory.allow_leaving_view: true if that is intended)"
            )
    n_r = measurer.fix_normal(frames)
    _check_start(cfg, K, D_true, T_hand_tag, P_tag, traj)
    return Setup(
        K,
        D_true,
        D_ref,
        d34,
        theta0,
        P_tag,
        T_hand_tag,
        traj,
        R_cam_tag_ref,
        float(z_all[0]),
        p_ref,
        n_r,
    )


REACH_SAMPLE_S = 0.5
REACH_TOL = 2e-3  # ‖(position error m, rotation error rad)‖ accepted from the IK


def _check_reachable(cfg: ExperimentConfig, robot: Panda, traj: TagTrajectory, q0) -> None:
    """Every desired tag pose (sampled every 0.5 s) has an IK solution within the joint limits
    (continuation from q0), so an unreachable trajectory is refused before running."""
    from clhbvs.robot import solve_ik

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


@dataclass
class RunResult:
    status: str  # completed | failed
    reason: str
    sim_duration_s: float
    n_ticks: int
    setup: Setup


def control_law_tick(K, gains: Gains, theta_hat, d34: float, pix, meas, kin, des):
    """Errors (13), (18) and the HBVS law (24)–(25) for one measured tick → (e_v, e_ω, law)."""
    e_v, e_w = extended_errors(pix[0], meas.alpha, meas.vartheta, des.p_ed, des.vartheta_d)
    law = hbvs_law(
        K,
        D_from_theta(theta_hat, d34),
        gains,
        pix[0],
        kin.bx,
        kin.J_v,
        kin.J_w,
        e_v,
        e_w,
        meas.vartheta,
        des.pdot_ed,
        des.varthetadot_d,
    )
    return e_v, e_w, law


def make_gains(cfg: ExperimentConfig) -> Gains:
    c = cfg.controller
    return Gains(np.array(c.Kp), np.array(c.Komega), c.lambda_v, c.lambda_omega)


def make_estimator(cfg: ExperimentConfig, S: Setup, t_e_s: float | None = None) -> Estimator:
    """The estimator of ``cfg.estimator`` at the control period; ``t_e_s`` overrides T_e."""
    e = cfg.estimator
    return Estimator(
        e.kind,
        S.theta0,
        e.gamma,
        e.kappa,
        e.rho,
        e.t_e_s if t_e_s is None else t_e_s,
        e.tau_d_s,
        1.0 / cfg.camera.fps,
        e.regressor_filter_s,
        d34=S.d34_used,
        window=e.window,
        sigma=e.sigma,
        window_timeout_s=e.window_timeout_s,
        scale_recovery=e.scale_recovery,
        scale_delay_s=e.scale_delay_s,
    )


def learning_tick(K, est: Estimator, t: float, pix, e_v, kin, qd7, law) -> np.ndarray:
    """One step of (34) from Q_e's measured pixel and its known base position → ξ (32)."""
    p_h = np.array([pix[0, 0], pix[0, 1], 1.0])
    Y1_qd = Y1_times_qdot(K, pix[0], e_v, kin.J_v @ qd7, kin.J_w @ qd7, law.eta1, law.eta2)
    Y2_Kpe = Y2_times(kin.bx, law.pdot_er, law.eta1)
    return est.step(t, Phi(K, p_h, kin.bx), y(K, p_h, kin.bx, est.d34), Y1_qd, Y2_Kpe)


def make_camera(cfg: ExperimentConfig, S: Setup, rng: np.random.Generator):
    c = cfg.camera
    if c.model == "ideal":
        return IdealCamera(
            S.K, S.D_true, S.P_tag, c.width_px, c.height_px, c.pixel_noise_std_px, rng
        )
    from clhbvs.vision.detect import TagDetector
    from clhbvs.vision.render import Renderer, SensorModel
    from clhbvs.vision.tag import make_texture

    renderer = Renderer(
        S.K,
        c.width_px,
        c.height_px,
        make_texture(cfg.robot.tag.size_m),
        c.supersample,
        c.background_gray,
    )
    s = c.sensor
    sensor = SensorModel(s.noise_std_gray, s.blur_sigma_px, s.gain, s.drop_probability)
    return RenderedCamera(
        S.K, S.D_true, S.P_tag, c.width_px, c.height_px, rng, renderer, TagDetector(), sensor
    )


COND_WARN = 1e4  # cond(Ĵ_p) above which the event log says the Jacobian is ill-conditioned
DIVERGED = 50.0  # ‖θ̂ − θ̂(0)‖ beyond 50·max(1, ‖θ̂(0)‖) stops the run


class FaultLog:
    """Writes an event when a fault condition starts and when it ends (not every tick)."""

    def __init__(self):
        self.active: dict[str, bool] = {}

    def update(self, t: float, name: str, state: bool | str, sink: Sink, detail: str = "") -> None:
        """``state``: whether the fault holds now (a non-empty string holds, as its detail)."""
        on = bool(state)
        if on != self.active.get(name, False):
            self.active[name] = on
            text = state if isinstance(state, str) and state else detail
            sink.write(
                "/clhbvs/events",
                t,
                {"t": t, "event": name if on else f"{name}_cleared", "detail": text if on else ""},
            )


class TargetLostPolicy:
    """q̇_c while the target is lost: hold, or hold then return to an earlier configuration."""

    def __init__(self, cfg: ExperimentConfig, dt: float):
        self.cfg = cfg.target_lost
        self.history: deque[tuple[float, np.ndarray]] = deque(
            maxlen=int(round((self.cfg.lookback_s + 1.0) / dt)) + 1
        )
        self.t_lost: float | None = None
        self.q_back: np.ndarray | None = None

    def seen(self, t: float, q: np.ndarray) -> None:
        self.history.append((t, q.copy()))
        self.t_lost, self.q_back = None, None

    def command(self, t: float, q: np.ndarray) -> np.ndarray:
        if self.t_lost is None:
            self.t_lost = t
            older = [qq for tt, qq in self.history if tt <= t - self.cfg.lookback_s]
            self.q_back = older[-1] if older else (self.history[0][1] if self.history else None)
        if (
            self.cfg.policy == "backoff"
            and self.q_back is not None
            and t - self.t_lost >= self.cfg.backoff_after_s
        ):
            return 2.0 * (self.q_back - q)  # joint-space return, 2 s⁻¹
        return np.zeros_like(q)


def run_experiment(
    cfg: ExperimentConfig,
    sink: Sink,
    setup: Setup | None = None,
    progress: Callable[[float], None] | None = None,
    stop: Callable[[], str | None] | None = None,
) -> RunResult:
    """Simulate the closed loop of (25) + (34) and write every control tick to ``sink``.
    ``stop()`` returning a reason ends the run after the current tick (status interrupted)."""
    S = setup or build_setup(cfg)
    K = S.K
    rng = np.random.default_rng(cfg.seed)
    fps = cfg.camera.fps
    dt = 1.0 / fps
    n_ticks = int(round(cfg.duration_s * fps)) + 1
    gains = make_gains(cfg)
    e = cfg.estimator
    est = make_estimator(cfg, S)
    theta_true = theta_from_D(S.D_true)
    theta_ref, d34_ref = theta_from_D(S.D_ref), float(S.D_ref[2, 3])
    measurer = HomographyMeasurer(K, S.p_ref)
    measurer.n_r = S.n_r
    camera = make_camera(cfg, S, rng)
    lost = TargetLostPolicy(cfg, dt)
    image_every = cfg.camera.log_images_every
    bump = cfg.camera.bump
    detector = ChangeDetector(dt, threshold=e.change_threshold) if e.change_detection else None
    last: dict | None = None  # the last valid measurement, logged while the target is lost
    faults = FaultLog()
    norm_theta0 = float(np.linalg.norm(S.theta0))

    # the desired trajectory is a known function of time: generate it ahead of the loop, as a
    # real-time reference generator would (≈ 70 µs a tick that the control tick need not pay)
    reference = [S.trajectory.sample(k * dt) for k in range(n_ticks)]
    desired = [
        desired_features(K, S.D_true, S.P_tag, pose, S.R_cam_tag_ref, S.z_ref) for pose in reference
    ]

    client = pb.connect(pb.DIRECT)
    try:
        robot = Panda(client, 1.0 / cfg.physics_hz, S.T_hand_tag, cfg.robot.velocity_gain)
        robot.reset(np.array(cfg.robot.q0))
        status, reason, t, k = "completed", "", 0.0, 0
        sink.write_calibration(0.0, K, cfg.camera.width_px, cfg.camera.height_px)
        cam_tf = (
            "base",
            "camera",
            -S.D_true[:, :3].T @ S.D_true[:, 3],
            matrix_to_quat_xyzw(S.D_true[:, :3].T),
        )
        for k in range(n_ticks):
            t = k * dt
            if bump is not None and t >= bump.t_s - 1e-9 and camera.D is S.D_true:
                camera.D = bumped_extrinsics(S.D_true, bump.rotation_deg, bump.translation_m)
                theta_true = theta_from_D(camera.D)
                cam_tf = (
                    "base",
                    "camera",
                    -camera.D[:, :3].T @ camera.D[:, 3],
                    matrix_to_quat_xyzw(camera.D[:, :3].T),
                )
                sink.write(
                    "/clhbvs/events",
                    t,
                    {
                        "t": t,
                        "event": "camera_bumped",
                        "detail": f"rotation {bump.rotation_deg} deg, "
                        f"translation {bump.translation_m} m",
                    },
                )
            q9, qd9 = robot.joint_state()
            kin = robot.kinematics(q9)
            D_est = D_from_theta(est.theta_hat, est.d34)  # where θ̂ puts the camera (viewers)
            R_est = project_to_so3(D_est[:, :3]).T
            t_est = D_est[:, 3]
            links = robot.link_poses() if k % LINK_TF_EVERY == 0 else []
            sink.write_transforms(
                t,
                [
                    cam_tf,
                    ("base", "camera_estimate", -R_est @ t_est, matrix_to_quat_xyzw(R_est)),
                    ("base", "tag", kin.bx[:3], matrix_to_quat_xyzw(kin.R_base_tag)),
                    *(("base", name, p, q) for name, p, q in links),
                ],
            )
            obs = camera.observe(kin.bx[:3], kin.R_base_tag)
            if obs.image is not None and image_every and k % image_every == 0:
                sink.write_image("/camera/image", t, encode_image(obs.image), "jpeg")
            pose_d, des = reference[k], desired[k]
            theta_hat, d34_tick = est.theta_hat, est.d34
            meas = None
            if obs.pixels is not None:
                try:
                    meas = measurer.measure(obs.pixels)
                except DegenerateMeasurement as exc:
                    obs = Observation(None, obs.pixels_true, obs.depths_true, obs.image, str(exc))
            visible = meas is not None
            if visible:
                pix = obs.pixels
                if lost.t_lost is not None:
                    sink.write(
                        "/clhbvs/events",
                        t,
                        {
                            "t": t,
                            "event": "target_reacquired",
                            "detail": f"lost for {t - lost.t_lost:.3f} s",
                        },
                    )
                lost.seen(t, q9[:7])
                e_v, e_w, law = control_law_tick(K, gains, theta_hat, d34_tick, pix, meas, kin, des)
                qd_c = robot.limit_command(q9, law.qdot_c)
                faults.update(t, "joint_limit", robot.at_limit(q9), sink)
                faults.update(
                    t,
                    "ill_conditioned_jacobian",
                    law.cond > COND_WARN,
                    sink,
                    f"cond(Ĵ_p) = {law.cond:.3g}",
                )
                xi = learning_tick(K, est, t, pix, e_v, kin, qd9[:7], law)
                if not np.all(np.isfinite(est.theta_hat)) or (
                    np.linalg.norm(est.theta_hat - S.theta0) > DIVERGED * max(1.0, norm_theta0)
                ):
                    status, reason = (
                        "failed",
                        (
                            f"the estimate diverged at t = {t:.3f} s (‖θ̂‖ = "
                            f"{np.linalg.norm(est.theta_hat):.3g}); stopped by the divergence guard"
                        ),
                    )
                    sink.write(
                        "/clhbvs/events",
                        t,
                        {"t": t, "event": "estimate_diverged", "detail": reason},
                    )
                    break
                p_h = np.array([pix[0, 0], pix[0, 1], 1.0])
                eps = prediction_error(K, p_h, kin.bx, theta_hat, d34_tick)
                if detector is not None:
                    if detector.update(t, est.window.t_frozen, float(eps @ eps)):
                        est.restart_learning(
                            t,
                            f"‖ε_p‖² rose {detector.ratio:.1f}× above its level after convergence",
                        )
                        detector.reset()
                last = {
                    "p": pix.reshape(-1).tolist(),
                    "e_v": e_v.tolist(),
                    "e_w": e_w.tolist(),
                    "vartheta": meas.vartheta.tolist(),
                    "alpha": meas.alpha,
                    "z_hat": law.z_hat,
                    "jp_cond": law.cond,
                    "eps_p": eps.tolist(),
                    "eps_p_ref": prediction_error(K, p_h, kin.bx, theta_ref, d34_ref).tolist(),
                }
            else:
                if lost.t_lost is None:
                    sink.write(
                        "/clhbvs/events", t, {"t": t, "event": "target_lost", "detail": obs.reason}
                    )
                if last is None:
                    status, reason = "failed", f"the target is not seen at the start ({obs.reason})"
                    break
                qd_c = robot.limit_command(q9, lost.command(t, q9[:7]))
                xi = est.xi()  # the estimator pauses
            sink.write(
                "/clhbvs/tick",
                t,
                {
                    "t": t,
                    "q": q9[:7].tolist(),
                    "qd": qd9[:7].tolist(),
                    "qd_c": qd_c.tolist(),
                    "tau": robot.tau.tolist(),
                    **last,
                    "p_d": des.p_d.reshape(-1).tolist(),
                    "vartheta_d": des.vartheta_d.tolist(),
                    "alpha_d": des.alpha_d,
                    "z_d": des.z_d,
                    "theta_hat": theta_hat.tolist(),
                    "d34_hat": d34_tick,
                    "xi": xi.tolist(),
                    "psi_min_eig": est.psi_min_eig,
                    "window_frozen": float(est.window.frozen),
                    "target_visible": float(visible),
                },
            )
            sink.write(
                "/clhbvs/ground_truth",
                t,
                {
                    "t": t,
                    "theta": theta_true.tolist(),
                    "d34": float(camera.D[2, 3]),
                    "z": float(obs.depths_true[0]),
                    "p_true": obs.pixels_true.reshape(-1).tolist(),
                    "x_base": kin.bx[:3].tolist(),
                    "x_d_base": pose_d.p.tolist(),
                },
            )
            for te, name, detail in est.events:
                sink.write("/clhbvs/events", te, {"t": te, "event": name, "detail": detail})
            est.events.clear()
            if progress is not None and k % 30 == 0:
                progress(t)
            if stop is not None and (why := stop()):
                status, reason = "interrupted", f"{why} at t = {t:.3f} s"
                break
            if k < n_ticks - 1:
                robot.qdot_c = qd_c
                robot.step(cfg.substeps)
        return RunResult(status, reason, t, k + 1, S)
    finally:
        pb.disconnect(client)
