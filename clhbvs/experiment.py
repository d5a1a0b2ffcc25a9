"""The one closed loop: clocks, rates and wiring. Owns no mathematics.

Physics at ``physics_hz``; the kinematic controller and the estimator at the camera rate with
zero-order hold of q̇_c. ``ClosedLoop`` joins the plant (the world side, plant.py) and the agent
(the controller side, agent.py) and writes every tick's records; it holds all loop state
(``reset`` once, then ``step(k)`` per control tick, as Gymnasium's ``Env``); ``run_experiment``
is the short driver.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from clhbvs.agent import Action, Agent
from clhbvs.camera import camera_centre, theta_from_D
from clhbvs.config import ExperimentConfig
from clhbvs.estimators import make_estimator
from clhbvs.frames import matrix_to_quat_xyzw, matrix_to_rotvec, project_to_so3
from clhbvs.lab import Lab
from clhbvs.learnt import learnt_record
from clhbvs.plant import Plant, Reading, Truth
from clhbvs.recording.records import (
    CameraInfo,
    Event,
    FrameTransform,
    GroundTruth,
    Image,
    TickRecord,
    Transforms,
)
from clhbvs.recording.sink import Sink
from clhbvs.robot import ArmModel
from clhbvs.world import World

LINK_TF_EVERY = 3  # robot link frames are logged at 10 Hz (for viewers); the rest every tick


@dataclass(frozen=True)
class Setup:
    """What the loop is given, fixed before it starts (setup.build_setup makes it): the world
    and what the lab knows of it."""

    world: World
    lab: Lab


@dataclass
class RunResult:
    status: str  # completed | failed | interrupted
    reason: str
    sim_duration_s: float
    n_ticks: int
    setup: Setup
    learnt: dict[str, str] | None = None  # learnt.learnt_record: what the kind learnt beyond D


def camera_frame(name: str, D: np.ndarray) -> FrameTransform:
    """The base → camera transform of extrinsics D (the camera's pose in {B})."""
    return FrameTransform("base", name, camera_centre(D), matrix_to_quat_xyzw(D[:, :3].T))


def make_agent(cfg: ExperimentConfig, setup: Setup, n_ticks: int) -> Agent:
    """The controller side of ``cfg``: it is given the lab's knowledge and its own sections."""
    lab, e, dt = setup.lab, cfg.estimator, 1.0 / cfg.camera.fps
    est = make_estimator(e, lab.theta0, lab.d34, dt)
    arm = ArmModel(cfg.physics_hz, lab.T_hand_tag)  # the nominal arm, a client of its own
    return Agent(
        lab, cfg.controller, cfg.target_lost, est, arm, e.change_detection,
        e.change_threshold, dt, n_ticks,
    )  # fmt: skip


class ClosedLoop:
    """(25) + (34) on the simulated Panda and camera; every tick's records go to ``sink``.

    ``step(k)`` returns the tick's record, or None when the run ended before one was made;
    ``status``/``reason`` say how it ended (``completed`` until something ends it).
    """

    def __init__(self, cfg: ExperimentConfig, setup: Setup, sink: Sink):
        self.cfg, self.S, self.sink = cfg, setup, sink
        self.dt = 1.0 / cfg.camera.fps
        self.n_ticks = int(round(cfg.duration_s * cfg.camera.fps)) + 1
        self.agent = make_agent(cfg, setup, self.n_ticks)
        self.plant = Plant(
            setup.world,
            cfg.camera,
            cfg.robot,
            cfg.physics_hz,
            cfg.substeps,
            cfg.seed,
            cfg.duration_s,
        )

    # ---- life cycle ----------------------------------------------------------------------
    def reset(self) -> None:
        w, c = self.S.world, self.cfg.camera
        self.status, self.reason, self.ended = "completed", "", False
        self.bumped = False
        self.theta_true = theta_from_D(w.D)
        self.cam_tf = camera_frame("camera", w.D)
        self.R_ref_true = w.D[:, :3] @ self.S.lab.R_base_tag_ref  # R_r of the reference image
        self.last_truth: dict | None = None
        self.agent.reset()
        self.plant.reset()
        self.sink.write(CameraInfo(0.0, self.S.lab.K, c.width_px, c.height_px))

    def close(self) -> None:
        self.agent.close()
        self.plant.close()

    def __enter__(self) -> ClosedLoop:
        self.reset()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def end(self, status: str, reason: str) -> None:
        self.status, self.reason, self.ended = status, reason, True

    def advance(self) -> None:
        """Hold q̇_c over one control period of physics steps."""
        self.plant.actuate(self.agent.qd_c)

    # ---- one control tick ----------------------------------------------------------------
    def step(self, k: int) -> TickRecord | None:
        t = k * self.dt
        self._maybe_bump(t)
        reading, truth = self.plant.sense(t)
        self._write_frames(k, t, truth)
        obs, every = reading.observation, self.cfg.camera.log_images_every
        if obs.image is not None and every and k % every == 0:
            from clhbvs.vision.render import encode_image  # only models that form images

            self.sink.write(Image(t, encode_image(obs.image), "jpeg"))
        est = self.agent.est
        theta_hat, d34 = est.theta_hat, est.d34  # those the law uses this tick
        action = self.agent.act(k, reading)
        for te, name, detail in action.events:
            self.sink.write(Event(te, name, detail))
        if action.ended is not None:
            self.end(*action.ended)
            return None
        rec = self._record(k, reading, action, theta_hat, d34)
        self.sink.write(rec)
        self.sink.write(self._truth(t, k, truth))
        self.sink.end_tick(t)
        # the estimator's events of this tick follow its end (each stamped with its own time)
        for te, name, detail in est.events:
            self.sink.write(Event(te, name, detail))
        est.events.clear()
        return rec

    def _record(self, k: int, reading: Reading, action: Action, theta_hat, d34) -> TickRecord:
        des, est, last = self.agent.desired[k], self.agent.est, self.agent.last
        assert last is not None  # a tick without any measurement so far ends the run
        return TickRecord(
            t=reading.t,
            q=reading.q[:7].tolist(),
            qd=reading.qd[:7].tolist(),
            qd_c=action.qd_c.tolist(),
            tau=self.plant.robot.tau.tolist(),
            **last,
            p_d=des.p_d.reshape(-1).tolist(),
            vartheta_d=des.vartheta_d.tolist(),
            alpha_d=des.alpha_d,
            z_d=des.z_d,
            theta_hat=theta_hat.tolist(),
            d34_hat=d34,
            xi=action.xi.tolist(),
            psi_min_eig=est.psi_min_eig,
            window_frozen=float(est.window.frozen),
            target_visible=float(action.visible),
            t_exposure=reading.t_image,
        )

    def _maybe_bump(self, t: float) -> None:
        bump = self.cfg.camera.bump
        if bump is None or self.bumped or t < bump.t_s - 1e-9:
            return
        D = self.plant.bump(bump.rotation_deg, bump.translation_m)
        self.bumped = True
        self.theta_true = theta_from_D(D)
        self.cam_tf = camera_frame("camera", D)
        detail = f"rotation {bump.rotation_deg} deg, translation {bump.translation_m} m"
        self.sink.write(Event(t, "camera_bumped", detail))

    def _write_frames(self, k: int, t: float, truth: Truth) -> None:
        R_hat, t_hat = self.agent.camera_estimate()  # where θ̂ puts the camera
        R_est = project_to_so3(R_hat).T
        kin = truth.kin
        links = self.plant.robot.link_poses() if k % LINK_TF_EVERY == 0 else []
        frames = [
            self.cam_tf,
            FrameTransform("base", "camera_estimate", -R_est @ t_hat, matrix_to_quat_xyzw(R_est)),
            FrameTransform("base", "tag", kin.p, matrix_to_quat_xyzw(kin.R_base_tag)),
            *(FrameTransform("base", name, p, q) for name, p, q in links),
        ]
        self.sink.write(Transforms(t, frames))

    def _truth(self, t: float, k: int, truth: Truth) -> GroundTruth:
        kin, kin_exp, shot = truth.kin, truth.kin_image, truth.shot
        D, lab = self.plant.D, self.S.lab
        R_cam_tag = D[:, :3] @ kin.R_base_tag
        corners = kin_exp.p + self.S.world.P_tag @ kin_exp.R_base_tag.T  # where seen
        # the noise-free pixels in the controller's frame (undistorted with K̂), as the measured
        return GroundTruth(
            t=t,
            theta=self.theta_true.tolist(),
            d34=float(D[2, 3]),
            z=self.plant.depth_now(kin, shot),
            p_true=lab.intrinsics.to_controller(shot.pixels_true).reshape(-1).tolist(),
            x_base=kin.p.tolist(),
            x_d_base=self.agent.reference[k].p.tolist(),
            vartheta_true=matrix_to_rotvec(R_cam_tag @ self.R_ref_true.T).tolist(),
            corners_base=corners.reshape(-1).tolist(),
        )


def run_experiment(
    cfg: ExperimentConfig,
    sink: Sink,
    setup: Setup,
    progress: Callable[[float], None] | None = None,
    stop: Callable[[], str | None] | None = None,
) -> RunResult:
    """Simulate the closed loop of (25) + (34) and write every control tick to ``sink``.
    ``stop()`` returning a reason ends the run after the current tick (status interrupted)."""
    loop = ClosedLoop(cfg, setup, sink)
    t, k = 0.0, 0
    with loop:
        for k in range(loop.n_ticks):
            t = k * loop.dt
            loop.step(k)
            if loop.ended:
                break
            if progress is not None and k % 30 == 0:
                progress(t)
            if stop is not None and (why := stop()):
                loop.end("interrupted", f"{why} at t = {t:.3f} s")
                break
            if k < loop.n_ticks - 1:
                loop.advance()
    learnt = learnt_record(loop.agent.est, setup.world, setup.lab)
    return RunResult(loop.status, loop.reason, t, k + 1, loop.S, learnt)
