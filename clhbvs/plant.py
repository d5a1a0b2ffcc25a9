"""The simulated plant: the Panda in pybullet, the camera, the joint encoders — the world side of
the loop. It holds the truth (``world.World``) and hands the controller only a ``Reading``; the
truth of each tick goes to the log as ``Truth``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from clhbvs._pybullet import pb
from clhbvs.arm import INTERFACES, RobotConfig
from clhbvs.camera import bumped_extrinsics, project
from clhbvs.cameras import CameraConfig, PinholeView, Shot, make_camera
from clhbvs.exposure import Clock, Exposure
from clhbvs.kinematics import TagPose
from clhbvs.observation import Reading
from clhbvs.robot import ArmModel, JointReading, Panda
from clhbvs.streams import stream
from clhbvs.world import World


@dataclass(frozen=True)
class Truth:
    """What only the simulator knows at the same tick."""

    kin: TagPose  # the tag's true pose now
    kin_image: TagPose  # … and when the image was exposed
    shot: Shot  # the frame, with its noise-free pixels and depths


class Plant:
    """The world side of the closed loop (``reset`` once, then ``sense`` / ``actuate`` per
    control tick, ``close`` at the end)."""

    def __init__(
        self,
        world: World,
        camera: CameraConfig,
        robot: RobotConfig,
        physics_hz: float,
        substeps: int,
        seed: int,
        horizon_s: float = 0.0,
    ):
        """``horizon_s``: how long it will run (the camera clock's error grows over it)."""
        self.world, self.cam_cfg, self.robot_cfg = world, camera, robot
        self.horizon_s = horizon_s
        self.physics_hz, self.substeps, self.seed = physics_hz, substeps, seed
        self.client: int | None = None
        self.twin: ArmModel | None = None
        self.D = world.D  # the true extrinsics now (a bump moves them)

    def reset(self) -> None:
        w, c, r = self.world, self.cam_cfg, self.robot_cfg
        view = PinholeView(w.K, w.D, w.P_tag, c.width_px, c.height_px, w.dist)
        self.camera = make_camera(c, w.tag_size, view, stream("camera", self.seed))
        self.client = pb.connect(pb.DIRECT)
        dt = 1.0 / self.physics_hz
        self.robot = Panda(self.client, dt, w.T_hand_tag, r.velocity_gain, urdf=w.urdf)
        self.robot.reset(np.array(r.q0))
        self.robot.stream = INTERFACES[r.interface].stream(r, dt)
        rng = stream("joint_noise", self.seed)
        self.joints = JointReading(r.joint_noise_std_rad, w.joint_offsets, rng)
        self.q_last: np.ndarray | None = None  # the last tick's reading (differenced q̇)
        clock = Clock(c.clock_offset_s, c.clock_drift_ppm)
        self.exposure = Exposure(
            c.latency_s, c.sensor.exposure_s, self.physics_hz, c.readout_s, clock, self.horizon_s
        )
        if self.exposure.active:  # the true kinematics at past instants
            self.twin = ArmModel(self.physics_hz, w.T_hand_tag, w.urdf)
        self.exposure.attach(self.robot)

    def close(self) -> None:
        if self.twin is not None:
            self.twin.close()
            self.twin = None
        if self.client is not None:
            pb.disconnect(self.client)
            self.client = None

    def bump(self, rotation_deg, translation_m) -> np.ndarray:
        """Knock the camera; returns its new extrinsics."""
        self.D = bumped_extrinsics(self.world.D, rotation_deg, translation_m)
        self.camera.set_extrinsics(self.D)
        return self.D

    def sense(self, t: float) -> tuple[Reading, Truth]:
        """The joint readings and the image of this tick, and their truth."""
        q9, qd9 = self.robot.joint_state()
        kin = TagPose(*self.robot.tag_pose())  # the truth: where the tag is
        q_read = self.joints.read(q9)
        kin_exp, q_image, ex = kin, None, self.exposure
        if ex.latency:
            kin_exp = TagPose(*self.twin.tag_pose(ex.mid(q9)))  # type: ignore[union-attr]
        if self.cam_cfg.timestamps and (ex.latency or ex.clock):
            q_image = self.joints.read(ex.stamped(q9, t))  # the joint state at the stamp
        pose_at = self._pose_at(q9) if ex.readout else None
        shot = self.camera.observe(kin_exp.p, kin_exp.R_base_tag, self._motion(q9), pose_at)
        t_image = t - ex.latency / self.physics_hz + (ex.clock.error(t) if ex.clock else 0.0)
        reading = Reading(
            t, q_read, self._velocity(q_read, qd9), q_image, t_image, shot.observation
        )
        return reading, Truth(kin, kin_exp, shot)

    def _velocity(self, q_read: np.ndarray, qd9: np.ndarray) -> np.ndarray:
        """q̇ as the controller reads it (robot.joint_velocity); at rest before the first tick."""
        if self.robot_cfg.joint_velocity == "simulator":
            return qd9
        last, self.q_last = self.q_last, q_read
        if last is None:
            return np.zeros_like(q_read)
        return (q_read - last) * (self.physics_hz / self.substeps)

    def _pose_at(self, q9: np.ndarray):
        """The tag's true pose dt s after the image's timestamp (a rolling shutter's rows)."""
        ex, twin = self.exposure, self.twin
        assert twin is not None

        def pose_at(dt: float) -> tuple[np.ndarray, np.ndarray]:
            return twin.tag_pose(ex.state_at(q9, ex.latency - dt * self.physics_hz))

        return pose_at

    def _motion(self, q9: np.ndarray) -> list | None:
        """The tag's true poses over the exposure, for a blurred frame (None: no exposure, or
        a rolling shutter, whose frame samples the motion itself)."""
        if not self.exposure.half or self.exposure.readout:
            return None
        return [self.twin.tag_pose(q) for q in self.exposure.during(q9)]  # type: ignore[union-attr]

    def actuate(self, qd_c: np.ndarray) -> None:
        """Hold q̇_c over one control period of physics steps."""
        self.robot.qdot_c = qd_c
        self.robot.step(self.substeps)

    def depth_now(self, kin: TagPose, shot: Shot) -> float:
        """The true depth of Q_e at the tick (the image's is latency_s older)."""
        if not self.exposure.latency:
            return float(shot.depths_true[0])
        return float(project(self.world.K, self.D, kin.p[None])[1][0])
