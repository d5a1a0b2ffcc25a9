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
from clhbvs.exposure import Exposure
from clhbvs.kinematics import Kinematics
from clhbvs.observation import Reading
from clhbvs.robot import ArmModel, JointReading, Panda
from clhbvs.streams import stream
from clhbvs.world import World


@dataclass(frozen=True)
class Truth:
    """What only the simulator knows at the same tick."""

    kin: Kinematics  # the tag's true pose now
    kin_image: Kinematics  # … and when the image was exposed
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
    ):
        self.world, self.cam_cfg, self.robot_cfg = world, camera, robot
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
        self.robot = Panda(self.client, dt, w.T_hand_tag, r.velocity_gain)
        self.robot.reset(np.array(r.q0))
        self.robot.stream = INTERFACES[r.interface].stream(r, dt)
        rng = stream("joint_noise", self.seed)
        self.joints = JointReading(r.joint_noise_std_rad, w.joint_offsets, rng)
        self.exposure = Exposure(c.latency_s, c.sensor.exposure_s, self.physics_hz)
        if self.exposure.active:  # the true kinematics at past instants
            self.twin = ArmModel(self.physics_hz, w.T_hand_tag)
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
        kin = self.robot.kinematics(q9)  # the truth: where the tag is
        q_read = self.joints.read(q9)
        kin_exp, q_image = kin, None
        if self.exposure.latency:
            q_exp = self.exposure.mid(q9)
            kin_exp = self.twin.kinematics(q_exp)  # type: ignore[union-attr]
            if self.cam_cfg.timestamps:  # paired with the joint state at the exposure
                q_image = self.joints.read(q_exp)
        shot = self.camera.observe(kin_exp.bx[:3], kin_exp.R_base_tag, self._motion(q9))
        t_image = t - self.exposure.latency / self.physics_hz
        reading = Reading(t, q_read, qd9, q_image, t_image, shot.observation)
        return reading, Truth(kin, kin_exp, shot)

    def _motion(self, q9: np.ndarray) -> list | None:
        """The tag's true poses over the exposure, for a blurred frame (None: no exposure)."""
        if not self.exposure.half:
            return None
        kins = [self.twin.kinematics(q) for q in self.exposure.during(q9)]  # type: ignore[union-attr]
        return [(k.bx[:3], k.R_base_tag) for k in kins]

    def actuate(self, qd_c: np.ndarray) -> None:
        """Hold q̇_c over one control period of physics steps."""
        self.robot.qdot_c = qd_c
        self.robot.step(self.substeps)

    def depth_now(self, kin: Kinematics, shot: Shot) -> float:
        """The true depth of Q_e at the tick (the image's is latency_s older)."""
        if not self.exposure.latency:
            return float(shot.depths_true[0])
        return float(project(self.world.K, self.D, kin.bx[None, :3])[1][0])
