"""The Franka Panda in pybullet: the simulated arm, its kinematic twins and IK.

Boundary conventions: pybullet quaternions are (x, y, z, w); ``calculateJacobian`` takes its
point relative to the link's centre of mass, expressed in the link's inertial frame.
The tag frame {E} is rigidly attached to ``panda_hand``: ``T_hand_tag``.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pybullet_data

from clhbvs._pybullet import pb
from clhbvs.frames import matrix_to_rotvec, quat_xyzw_to_matrix, rotvec_to_matrix, skew
from clhbvs.franka import VelocityStream
from clhbvs.kinematics import Kinematics
from clhbvs.urdf import panda_urdf

ARM_JOINTS = list(range(7))
FINGER_JOINTS = [9, 10]
MOVABLE = ARM_JOINTS + FINGER_JOINTS  # pybullet's DoF order for dynamics calls
_ZEROS = [0.0] * len(MOVABLE)
_AT_REST = [[0.0]] * len(MOVABLE)  # resetJointStatesMultiDof's velocities
HAND_LINK = 8
FINGER_OPENING_M = 0.02


class Panda:
    """Torque-controlled Panda with a computed-torque joint-velocity loop at the physics rate.

    The loop: q̈* = k_v (q̇_c − q̇); τ = ID(q, q̇, q̈*) (pybullet's inverse dynamics, which
    includes gravity and Coriolis terms), clamped to the URDF efforts.
    """

    def __init__(
        self,
        client: int,
        physics_dt: float,
        T_hand_tag: np.ndarray,
        velocity_gain: float = 150.0,
        limit_margin_rad: float = 0.05,
        urdf: str = "",
    ):
        """``urdf``: the file to load (urdf.panda_urdf: nominal by default, or the arm as built)."""
        self.client = client
        self.dt = physics_dt
        self.kv = velocity_gain
        self.limit_margin = limit_margin_rad
        pb.setTimeStep(physics_dt, physicsClientId=client)
        pb.setGravity(0, 0, -9.81, physicsClientId=client)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        self.body = pb.loadURDF(
            urdf or panda_urdf(),
            useFixedBase=True,
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=client,
        )
        for j in range(-1, pb.getNumJoints(self.body, physicsClientId=client)):
            pb.changeDynamics(
                self.body, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=client
            )
        info = [pb.getJointInfo(self.body, j, physicsClientId=client) for j in MOVABLE]
        self.q_lower = np.array([i[8] for i in info[:7]])
        self.q_upper = np.array([i[9] for i in info[:7]])
        self.effort = np.array([i[10] for i in info])
        self.qd_max = np.array([i[11] for i in info[:7]])
        # default velocity motors would fight the torques: disable them
        pb.setJointMotorControlArray(
            self.body,
            MOVABLE,
            pb.VELOCITY_CONTROL,
            forces=[0.0] * len(MOVABLE),
            physicsClientId=client,
        )
        self.T_hand_tag = np.asarray(T_hand_tag, float)
        # Poses come from the hand's centre-of-mass frame (getLinkState's worldLinkFrame* outputs
        # are rounded to float32, too coarse for finite differences). calculateJacobian at the
        # inertial offset is the Jacobian of the centre of mass (checked against finite
        # differences); other points are moved there by J_w.
        dyn = pb.getDynamicsInfo(self.body, HAND_LINK, physicsClientId=client)
        self._com_local = list(dyn[3])
        R_hand_inertial = quat_xyzw_to_matrix(dyn[4])
        self._T_inertial_tag = np.eye(4)
        self._T_inertial_tag[:3, :3] = R_hand_inertial.T @ self.T_hand_tag[:3, :3]
        self._T_inertial_tag[:3, 3] = R_hand_inertial.T @ (self.T_hand_tag[:3, 3] - dyn[3])
        self.qdot_c = np.zeros(7)
        self.tau = np.zeros(7)
        # a franka.VelocityStream between q̇_c and the velocity loop, or None
        self.stream: VelocityStream | None = None
        # a deque that receives q (9,) at the start of every physics step, or None
        self.history: deque | None = None
        n_links = pb.getNumJoints(self.body, physicsClientId=client)
        self._links = list(range(n_links))
        self.link_names = [
            pb.getJointInfo(self.body, j, physicsClientId=client)[12].decode() for j in self._links
        ]
        self._inertial_inv = [
            pb.invertTransform(*pb.getDynamicsInfo(self.body, j, physicsClientId=client)[3:5])
            for j in self._links
        ]

    # ---- state ---------------------------------------------------------------------------
    def reset(self, q0: np.ndarray) -> None:
        for j, qj in zip(ARM_JOINTS, q0):
            pb.resetJointState(self.body, j, float(qj), 0.0, physicsClientId=self.client)
        for j in FINGER_JOINTS:
            pb.resetJointState(self.body, j, FINGER_OPENING_M, 0.0, physicsClientId=self.client)
        self.qdot_c = np.zeros(7)
        self.tau = np.zeros(7)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) of all 9 DoFs (arm first, then the fingers)."""
        st = pb.getJointStates(self.body, MOVABLE, physicsClientId=self.client)
        return np.array([s[0] for s in st]), np.array([s[1] for s in st])

    # ---- kinematics ----------------------------------------------------------------------
    def kinematics_at(self, q9: np.ndarray) -> Kinematics:
        """``kinematics`` at configuration q9, for a kinematic model: it moves this body there
        (use a twin in its own client, never the simulated robot)."""
        self._move_to(q9)
        return self.kinematics(q9)

    def tag_pose_at(self, q9: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``tag_pose`` at configuration q9 (as ``kinematics_at``, without the Jacobians)."""
        self._move_to(q9)
        return self.tag_pose()

    def _move_to(self, q9: np.ndarray) -> None:
        values = [[v] for v in q9.tolist()]
        pb.resetJointStatesMultiDof(
            self.body, MOVABLE, values, _AT_REST, physicsClientId=self.client
        )

    def hand_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, R_base_hand) of the hand link's inertial frame: a hand-fixed frame."""
        ls = pb.getLinkState(
            self.body, HAND_LINK, computeForwardKinematics=True, physicsClientId=self.client
        )
        return np.array(ls[0]), quat_xyzw_to_matrix(ls[1])

    def tag_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position of Q_e, R_base_tag) in {B} at the current state."""
        c, R = self.hand_pose()
        return c + R @ self._T_inertial_tag[:3, 3], R @ self._T_inertial_tag[:3, :3]

    def kinematics(self, q9: np.ndarray) -> Kinematics:
        """bx(q), J_v(q), J_ω(q) of Q_e at the current state: what the controller knows (21)."""
        c, R_c = self.hand_pose()
        p = c + R_c @ self._T_inertial_tag[:3, 3]
        Jt, Jr = pb.calculateJacobian(
            self.body, HAND_LINK, self._com_local, q9.tolist(), _ZEROS, _ZEROS,
            physicsClientId=self.client,
        )  # fmt: skip
        J_w = np.asarray(Jr)[:, :7]
        J_v = np.zeros((4, 7))
        J_v[:3] = np.asarray(Jt)[:, :7] - skew((p - c).tolist()) @ J_w  # v_x = v_c + ω × (x − c)
        bx = np.ones(4)
        bx[:3] = p
        return Kinematics(bx, J_v, J_w, R_c @ self._T_inertial_tag[:3, :3])

    def link_poses(self) -> list[tuple[str, tuple, tuple]]:
        """(link name, position, quaternion xyzw) of every link's URDF frame in {B}, from the
        centre-of-mass frames (double precision): T_link = T_com · T_inertial⁻¹."""
        c = self.client
        states = pb.getLinkStates(
            self.body, self._links, computeForwardKinematics=True, physicsClientId=c
        )
        return [
            (name, *pb.multiplyTransforms(s[0], s[1], *inv, physicsClientId=c))
            for name, s, inv in zip(self.link_names, states, self._inertial_inv)
        ]

    # ---- low-level control ---------------------------------------------------------------
    def limit_command(self, q: np.ndarray, qdot_c: np.ndarray) -> np.ndarray:
        """Respect joint velocity limits (uniform scaling keeps the direction) and position
        limits (no velocity that would carry a joint past its margin within 0.1 s)."""
        lo = (self.q_lower + self.limit_margin - q[:7]) / 0.1
        hi = (self.q_upper - self.limit_margin - q[:7]) / 0.1
        # np.clip's arithmetic, without its dispatch (the same values)
        qd = np.minimum(np.maximum(qdot_c, np.minimum(lo, 0.0)), np.maximum(hi, 0.0))
        ratio = (np.abs(qd) / self.qd_max).max()
        return qd / ratio if ratio > 1.0 else qd

    def centering(self, q: np.ndarray, speed: float) -> np.ndarray:
        """A pull towards mid-range, ``speed`` (rad/s) × the joint's distance from its mid-range
        over its half-range: ``speed`` at a limit, 0 at the middle. (7,)"""
        mid, half = 0.5 * (self.q_upper + self.q_lower), 0.5 * (self.q_upper - self.q_lower)
        return speed * (mid - q[:7]) / half

    def at_limit(self, q: np.ndarray) -> str:
        """'' or a description of the joints within their position-limit margin."""
        near = (q[:7] <= self.q_lower + self.limit_margin) | (
            q[:7] >= self.q_upper - self.limit_margin
        )
        if not near.any():
            return ""
        return ", ".join(f"joint {j + 1} at {q[j]:.3f} rad" for j in np.flatnonzero(near))

    def step(self, n_steps: int) -> None:
        """Advance n physics steps tracking ``self.qdot_c`` (zero-order hold), through
        ``self.stream`` (one command per physics step) when one is set."""
        # plain Python floats in this loop (990 Hz): numpy calls on 9-vectors cost more than
        # the arithmetic; the values are the same IEEE doubles either way
        c, body, kv = self.client, self.body, self.kv
        qc = held = self.qdot_c.tolist()
        effort = self.effort.tolist()
        tau = self.tau.tolist()
        stream, history = self.stream, self.history
        for _ in range(n_steps):
            if stream is not None:
                qc = stream.next(held)
            st = pb.getJointStates(body, MOVABLE, physicsClientId=c)
            q = [s[0] for s in st]
            qd = [s[1] for s in st]
            if history is not None:
                history.append(q)
            qdd = [kv * (qc[i] - qd[i]) for i in range(7)]
            qdd += [400.0 * (FINGER_OPENING_M - q[i]) - 40.0 * qd[i] for i in (7, 8)]  # fingers
            tau = [  # clamped to ±effort (comparisons: cheaper than min/max calls)
                e if t > e else (-e if t < -e else t)
                for t, e in zip(
                    pb.calculateInverseDynamics(body, q, qd, qdd, physicsClientId=c), effort
                )
            ]
            pb.setJointMotorControlArray(
                body, MOVABLE, pb.TORQUE_CONTROL, forces=tau, physicsClientId=c
            )
            pb.stepSimulation(physicsClientId=c)
        self.tau = np.array(tau[:7])


class ArmModel:
    """A kinematic model of the arm in a pybullet client of its own: the kinematics at any
    configuration without touching the simulated robot. The controller's is built from the
    lab's nominal arm and tag mount; the plant's (for past instants) from the world's."""

    def __init__(self, physics_hz: float, T_hand_tag: np.ndarray, urdf: str = ""):
        self.client = pb.connect(pb.DIRECT)
        self.panda = Panda(self.client, 1.0 / physics_hz, T_hand_tag, urdf=urdf)
        self.q_lower, self.q_upper = self.panda.q_lower, self.panda.q_upper

    def kinematics(self, q9: np.ndarray) -> Kinematics:
        return self.panda.kinematics_at(q9)

    def tag_pose(self, q9: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position of Q_e, R_base_tag) at q9."""
        return self.panda.tag_pose_at(q9)

    def limit_command(self, q: np.ndarray, qdot_c: np.ndarray) -> np.ndarray:
        return self.panda.limit_command(q, qdot_c)

    def centering(self, q: np.ndarray, speed: float) -> np.ndarray:
        return self.panda.centering(q, speed)

    def at_limit(self, q: np.ndarray) -> str:
        return self.panda.at_limit(q)

    def close(self) -> None:
        if self.client is not None:
            pb.disconnect(self.client)
            self.client = None


class JointReading:
    """The joint positions as the controller reads them: q + the arm's fixed zero offsets (a
    kinematic calibration error) + white noise per tick. With both at 0 the reading is the
    state itself."""

    def __init__(self, noise_std_rad: float, offsets: np.ndarray, rng: np.random.Generator):
        self.sigma = noise_std_rad
        self.rng = rng
        self.offset = np.asarray(offsets, float)
        self.exact = noise_std_rad == 0.0 and not self.offset.any()

    def read(self, q9: np.ndarray) -> np.ndarray:
        """q as read (9,)."""
        if self.exact:
            return q9
        q = q9.copy()
        q[:7] += self.offset + (self.rng.normal(0.0, self.sigma, 7) if self.sigma > 0 else 0.0)
        return q


def tag_mount(
    size_m: float, center_hand_m, turn_rad: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """T_hand_tag (4, 4) and the tag points P_tag (4, 3) in the tag frame.

    The square plate is mounted on the side of the hand, facing along hand +x (tag z = hand x),
    its "up" (tag y) along hand −z, so that with the hand pointing down the tag faces forward.
    ``center_hand_m`` is the plate centre in the hand frame; ``turn_rad`` (a rotation vector in
    the tag frame) turns the plate about its centre (a mount error). Q_1 = Q_e is the corner at
    (−s/2, −s/2): Q_1..Q_4 run bottom-left, bottom-right, top-right, top-left as seen facing it.
    """
    s = size_m
    R_hand_tag = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    if turn_rad is not None and np.any(turn_rad):
        R_hand_tag = R_hand_tag @ rotvec_to_matrix(np.asarray(turn_rad, float))
    T = np.eye(4)
    T[:3, :3] = R_hand_tag
    T[:3, 3] = np.asarray(center_hand_m, float) + R_hand_tag @ np.array([-s / 2, -s / 2, 0.0])
    P_tag = np.array([[0.0, 0.0, 0.0], [s, 0.0, 0.0], [s, s, 0.0], [0.0, s, 0.0]])
    return T, P_tag


REACH_TOL = 2e-3  # ‖(position error m, rotation error rad)‖ a pose counts as reached by the IK


def solve_ik(
    robot: Panda,
    p_target: np.ndarray,
    R_target: np.ndarray,
    q_seed: np.ndarray,
    iterations: int = 200,
    tol: float = 1e-7,
) -> tuple[np.ndarray, float]:
    """Damped least-squares IK for the tag pose (Q_e position and R_base_tag), within the joint
    limits, with a null-space pull towards mid-range. Leaves the robot at the solution.
    Returns (q, final pose-error norm)."""
    mid = 0.5 * (robot.q_lower + robot.q_upper)
    lo, hi = robot.q_lower + 0.05, robot.q_upper - 0.05
    q = np.clip(np.asarray(q_seed, float), lo, hi)
    err = np.inf
    fingers = [FINGER_OPENING_M] * 2
    for _ in range(iterations):
        robot.reset(q)
        kin = robot.kinematics(np.concatenate([q, fingers]))  # its pose is tag_pose()'s
        e = np.concatenate([p_target - kin.bx[:3], matrix_to_rotvec(R_target @ kin.R_base_tag.T)])
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        J = np.vstack([kin.J_v[:3], kin.J_w])
        J_pinv = J.T @ np.linalg.inv(J @ J.T + 1e-6 * np.eye(6))
        # null-space pull towards mid-range only far from the goal, so the last steps converge
        pull = 0.05 if err > 1e-4 else 0.0
        q = np.clip(q + J_pinv @ e + (np.eye(7) - J_pinv @ J) @ (pull * (mid - q)), lo, hi)
    return q, err
