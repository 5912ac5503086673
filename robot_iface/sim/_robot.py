"""``SimRobot``: the PyBullet mobile manipulator, an implementation of ``robot_iface.Robot``.

Control runs every physics step: the arm is in pure torque control (its default velocity
motors are disabled) with joint-space impedance plus gravity compensation, clipped to the
strength profile's torque limits; that clipping is the only thing that limits how hard the
robot pulls. The fingers are velocity motors whose force limit is the grip force, so a
grasp holds exactly as much as its friction allows.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt
import pybullet as p

from articulation import FloatArray, Pose, readonly
from articulation.errors import InvalidInputError
from robot_iface.robot import BasePose, CameraIntrinsics, JointState, RGBDFrame, Wrench
from robot_iface.sim._camera import (
    KINECT_QVGA,
    KINECT_VGA,
    R_LINK_OPTICAL,
    render,
    spoil_depth,
)
from robot_iface.sim._spec import KitchenSpec, load_kitchen
from robot_iface.sim._urdf import (
    ARM_JOINT_NAMES,
    GEOMETRY,
    HANDLE_LINK,
    arm_urdf,
    robot_urdf,
)
from robot_iface.sim._world import SimWorld


@dataclass(frozen=True, slots=True, eq=False)
class StrengthProfile:
    """How strong the robot is: arm joint torque limits (N m) and the grip force limit (N).

    With ``counterbalanced`` the arm's weight is carried by a passive counterbalance (as on
    the PR2) and only the impedance torque is clipped to the limits; otherwise gravity
    compensation shares the motors' limits.
    """

    name: str
    arm_torque_limits: tuple[float, ...]
    max_grip_force_n: float
    counterbalanced: bool = False


#: A PR2-class arm: pulls at most about 45 N at a handle in front of the base.
DEFAULT_STRENGTH = StrengthProfile(
    "default", (7.0, 7.0, 5.5, 5.5, 2.0, 2.0, 1.6), 80.0, counterbalanced=True
)
#: The Franka Panda's own limits.
STRONG_STRENGTH = StrengthProfile("strong", (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0), 140.0)
STRENGTH_PROFILES = {s.name: s for s in (DEFAULT_STRENGTH, STRONG_STRENGTH)}

#: Arm joint position limits of the Panda, radians.
ARM_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
ARM_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: The arm folded low to the right, out of the camera's view.
ARM_HOME = np.array([-1.4, 0.3, 0.0, -2.9, 0.0, 1.6, 0.785])
#: Default impedance, used until the first ``command_arm``.
DEFAULT_STIFFNESS = np.array([400.0, 400.0, 300.0, 300.0, 60.0, 60.0, 30.0])
DEFAULT_DAMPING = np.array([40.0, 40.0, 30.0, 30.0, 5.0, 5.0, 2.0])
#: Fingertip travel per finger, metres; a fully open gripper is 0.08 m wide.
FINGER_TRAVEL_M = 0.04
#: Pad friction of the fingers (PyBullet multiplies it with the handle's).
FINGER_FRICTION = 1.0
#: Extra IK seeds: postures that point the gripper forward at several heights.
IK_SEEDS = (
    np.array([0.0, 0.3, 0.0, -1.6, 0.0, 3.4, 0.785]),
    np.array([0.0, -0.5, 0.0, -2.6, 0.0, 3.6, 0.785]),
    np.array([0.0, 0.8, 0.0, -1.2, 0.0, 3.0, 0.785]),
    np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]),
)
IK_RANDOM_SEEDS = 10
#: Seeds drawn close to ``q_seed`` (0.25 rad) before any far one, to stay in its configuration.
IK_NEAR_SEEDS = 3
#: The shoulder (joint 2) in the arm mount frame, and an upper bound of the distance from it
#: to the tool point (the sum of the link lengths), metres.
SHOULDER_IN_ARM = np.array([0.0, 0.0, 0.333])
MAX_REACH_M = 1.17
#: IK acceptance tolerances.
IK_POSITION_TOLERANCE_M = 1e-3
IK_ORIENTATION_TOLERANCE_RAD = 1e-2
#: Base driving speeds.
BASE_SPEED_M_S, BASE_YAW_RATE_RAD_S = 0.4, 0.8


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Configuration of a simulated robot in a kitchen.

    Attributes
    ----------
    kitchen : a shipped kitchen's name, a spec file path, or a ``KitchenSpec``.
    seed : drives every random draw (depth noise, prior map errors).
    strength : ``"default"`` (about 45 N at the handle), ``"strong"``, or a profile.
    renderer : ``"auto"`` (EGL when available, else TinyRenderer), ``"egl"`` or ``"tiny"``.
    time_step_s : physics step, seconds.
    start : base pose at start (default: the kitchen's).
    torso_height_m : torso lift at start.
    camera_noise : False gives exact depth (still with range limits, edges, specular holes).
    """

    kitchen: str | Path | KitchenSpec = "kitchen1"
    seed: int = 0
    strength: str | StrengthProfile = "default"
    renderer: str = "auto"
    time_step_s: float = 1.0 / 240.0
    start: BasePose | None = None
    torso_height_m: float = 0.2
    camera_noise: bool = True
    robot_id: str = "sim_robot"


def _resolve_strength(value: str | StrengthProfile) -> StrengthProfile:
    if isinstance(value, StrengthProfile):
        if len(value.arm_torque_limits) != 7:
            raise InvalidInputError(
                f"a strength profile needs 7 arm torque limits (got {len(value.arm_torque_limits)})"
            )
        return value
    if value not in STRENGTH_PROFILES:
        raise InvalidInputError(
            f"unknown strength profile {value!r} (must be one of: {', '.join(STRENGTH_PROFILES)})"
        )
    return STRENGTH_PROFILES[value]


class SimRobot:
    """The simulated mobile manipulator in a simulated kitchen (a ``Robot``).

    Use as a context manager: ``with SimRobot(SimConfig(kitchen="kitchen1")) as robot:``.
    ``robot.world`` is the evaluation interface (ground truth); skills must not use it.
    """

    def __init__(self, config: SimConfig | None = None) -> None:
        config = SimConfig() if config is None else config
        if not 1e-4 <= config.time_step_s <= 0.02:
            raise InvalidInputError(
                f"time_step_s must lie in [1e-4, 0.02] s (got {config.time_step_s})"
            )
        if config.renderer not in ("auto", "egl", "tiny"):
            raise InvalidInputError(f"renderer must be auto, egl or tiny (got {config.renderer!r})")
        kitchen = (
            config.kitchen
            if isinstance(config.kitchen, KitchenSpec)
            else load_kitchen(config.kitchen)
        )
        self.config = config
        self.strength = _resolve_strength(config.strength)
        self._rng = np.random.default_rng([int(config.seed), 1])
        self._closed = True
        self.world = SimWorld(
            kitchen, seed=config.seed, time_step_s=config.time_step_s, renderer=config.renderer
        )
        self._closed = False
        self._kin = -1
        self._pending_s = 0.0
        # fault injection and supervision (robot_iface.sim._faults): see add_step_hook
        self._step_hooks: list[Callable[[SimRobot], None]] = []
        self._arm_errors: dict[str, str] = {}
        try:
            self._renderer = self.world.renderer
            self._load_robot(config)
        except Exception:
            self.close()
            raise

    # construction -------------------------------------------------------------------------------
    def _load_robot(self, config: SimConfig) -> None:
        c = self.world.client
        self.body = p.loadURDF(
            self.world._write("robot", robot_urdf()),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=c,
        )
        self._joints: dict[str, int] = {}
        self._links: dict[str, int] = {}
        for j in range(p.getNumJoints(self.body, physicsClientId=c)):
            info = p.getJointInfo(self.body, j, physicsClientId=c)
            self._joints[info[1].decode()] = j
            self._links[info[12].decode()] = j
        self._movable = [
            j
            for j in range(p.getNumJoints(self.body, physicsClientId=c))
            if p.getJointInfo(self.body, j, physicsClientId=c)[2] != p.JOINT_FIXED
        ]
        self._arm = [self._joints[n] for n in ARM_JOINT_NAMES]
        self._fingers = [self._joints["panda_finger_joint1"], self._joints["panda_finger_joint2"]]
        self._base = [self._joints["base_x"], self._joints["base_y"], self._joints["base_yaw"]]
        self._torso = self._joints["torso_lift"]
        self._head = [self._joints["head_pan"], self._joints["head_tilt"]]
        self._tcp = self._links["gripper_tcp"]
        self._hand = self._links["panda_hand"]
        self._head_link = self._links["head_link"]
        self._gripper_links = frozenset(
            {
                self._hand,
                self._links["panda_leftfinger"],
                self._links["panda_rightfinger"],
                self._tcp,
            }
        )
        # the arm's links from the first Panda joint outwards, hand and fingers included
        first_arm = self._arm[0]
        self._arm_links = frozenset(
            j
            for j in range(p.getNumJoints(self.body, physicsClientId=c))
            if j >= first_arm and j not in (self._head_link, *self._head)
        )
        for j in range(p.getNumJoints(self.body, physicsClientId=c)):
            p.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        for f in self._fingers:
            p.changeDynamics(
                self.body,
                f,
                lateralFriction=FINGER_FRICTION,
                spinningFriction=0.002,
                rollingFriction=0.0,
                frictionAnchor=True,
                physicsClientId=c,
            )
        # A parallel gripper: the fingers are geared together, so a sideways push goes into
        # the hand, not into one finger's motor.
        gear = p.createConstraint(
            self.body,
            self._fingers[0],
            self.body,
            self._fingers[1],
            p.JOINT_GEAR,
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            physicsClientId=c,
        )
        p.changeConstraint(gear, gearRatio=-1.0, erp=0.2, maxForce=2000.0, physicsClientId=c)
        start = config.start or BasePose(*self.world.kitchen.robot_start)
        torso = float(np.clip(config.torso_height_m, 0.0, GEOMETRY.torso_travel))
        for j, v in zip(self._base, start.as_array(), strict=True):
            p.resetJointState(self.body, j, float(v), physicsClientId=c)
        p.resetJointState(self.body, self._torso, torso, physicsClientId=c)
        for j, v in zip(self._arm, ARM_HOME, strict=True):
            p.resetJointState(self.body, j, float(v), physicsClientId=c)
        for f in self._fingers:
            p.resetJointState(self.body, f, FINGER_TRAVEL_M, physicsClientId=c)
        # Arm: the default velocity motors would fight the torques; switch them off.
        p.setJointMotorControlArray(
            self.body, self._arm, p.VELOCITY_CONTROL, forces=[0.0] * 7, physicsClientId=c
        )
        self._base_target = start.as_array()
        self._torso_target = torso
        self._head_target = np.zeros(2)
        self._finger_velocity = 0.05
        self._finger_force = 20.0
        self._q_eq = ARM_HOME.copy()
        self._stiffness = DEFAULT_STIFFNESS.copy()
        self._damping = DEFAULT_DAMPING.copy()
        self._last_tau = np.zeros(7)
        self._kinematics_client()
        self._hold_actuators()

    def _kinematics_client(self) -> None:
        """A second, physics-free client with the arm alone: FK/IK never touch the world."""
        self._kin = p.connect(p.DIRECT)
        self._kin_body = p.loadURDF(
            self.world._write("arm", arm_urdf()), useFixedBase=True, physicsClientId=self._kin
        )
        names = {
            p.getJointInfo(self._kin_body, j, physicsClientId=self._kin)[1].decode(): j
            for j in range(p.getNumJoints(self._kin_body, physicsClientId=self._kin))
        }
        links = {
            p.getJointInfo(self._kin_body, j, physicsClientId=self._kin)[12].decode(): j
            for j in range(p.getNumJoints(self._kin_body, physicsClientId=self._kin))
        }
        self._kin_arm = [names[n] for n in ARM_JOINT_NAMES]
        self._kin_tcp = links["gripper_tcp"]

    # actuators --------------------------------------------------------------------------------------
    def _hold_actuators(self) -> None:
        c, b = self.world.client, self.body
        p.setJointMotorControlArray(
            b,
            self._base,
            p.POSITION_CONTROL,
            targetPositions=self._base_target.tolist(),
            forces=[1e5] * 3,
            positionGains=[0.3] * 3,
            physicsClientId=c,
        )
        p.setJointMotorControl2(
            b,
            self._torso,
            p.POSITION_CONTROL,
            targetPosition=self._torso_target,
            force=1e5,
            maxVelocity=0.15,
            physicsClientId=c,
        )
        p.setJointMotorControlArray(
            b,
            self._head,
            p.POSITION_CONTROL,
            targetPositions=self._head_target.tolist(),
            forces=[50.0, 50.0],
            physicsClientId=c,
        )
        p.setJointMotorControlArray(
            b,
            self._fingers,
            p.VELOCITY_CONTROL,
            targetVelocities=[self._finger_velocity] * 2,
            forces=[self._finger_force] * 2,
            physicsClientId=c,
        )

    def _arm_torques(self) -> FloatArray:
        c, b = self.world.client, self.body
        states = p.getJointStates(b, self._movable, physicsClientId=c)
        q_all = [s[0] for s in states]
        zeros = [0.0] * len(q_all)
        gravity = np.asarray(p.calculateInverseDynamics(b, q_all, zeros, zeros, physicsClientId=c))
        idx = [self._movable.index(j) for j in self._arm]
        q = np.array([q_all[i] for i in idx])
        dq = np.array([states[i][1] for i in idx])
        active = self._stiffness * (self._q_eq - q) - self._damping * dq
        limits = np.array(self.strength.arm_torque_limits)
        if self.strength.counterbalanced:
            return np.asarray(np.clip(active, -limits, limits) + gravity[idx])
        return np.asarray(np.clip(active + gravity[idx], -limits, limits))

    def _substep(self) -> None:
        tau = self._arm_torques()
        self._last_tau = tau
        p.setJointMotorControlArray(
            self.body,
            self._arm,
            p.TORQUE_CONTROL,
            forces=tau.tolist(),
            physicsClientId=self.world.client,
        )
        self.world.pre_step()
        p.stepSimulation(physicsClientId=self.world.client)
        self.world.time_s += self.world.time_step_s
        if self._step_hooks:
            for hook in tuple(self._step_hooks):
                hook(self)

    def _run(self, seconds: float) -> None:
        for _ in range(max(1, round(seconds / self.world.time_step_s))):
            self._substep()

    # Robot protocol: identity and clock ---------------------------------------------------------
    @property
    def robot_id(self) -> str:
        """Stable identifier of this robot."""
        return self.config.robot_id

    def now(self) -> float:
        """Simulated time, seconds."""
        return self.world.time_s

    def step(self, dt_s: float) -> None:
        """Advance ``dt_s`` seconds in whole physics steps.

        The remainder is carried to the next call, so the clock keeps pace with the sum of
        the requested cycles (e.g. 0.01 s at 1/240 s steps: 2 or 3 steps per call).
        """
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise InvalidInputError(f"dt_s must be a positive number of seconds (got {dt_s})")
        self._pending_s += dt_s
        n = math.floor(self._pending_s / self.world.time_step_s + 1e-9)
        self._pending_s -= n * self.world.time_step_s
        for _ in range(n):
            self._substep()

    # base and torso ---------------------------------------------------------------------------------
    def base_pose(self) -> BasePose:
        """Pose of the base in the world (perfect localisation)."""
        x, y, yaw = (
            s[0] for s in p.getJointStates(self.body, self._base, physicsClientId=self.world.client)
        )
        return BasePose(x, y, yaw)

    def _contacts(self) -> dict[tuple[int, int, int], float]:
        """Penetrating contacts that stop the base: (robot link, body, link) -> depth (m, < 0)."""
        c = self.world.client
        out: dict[tuple[int, int, int], float] = {}

        def add(cp: Any) -> None:
            key = (int(cp[3]), int(cp[2]), int(cp[4]))
            out[key] = min(out.get(key, 0.0), float(cp[8]))

        static = (
            self.world.structure,
            *self.world.bodies.values(),
            *self.world.doors.obstacles.values(),
        )
        for other in static:
            for cp in p.getContactPoints(self.body, other, physicsClientId=c):
                gripper_on_handle = cp[3] in self._gripper_links and cp[4] == HANDLE_LINK
                if not gripper_on_handle and cp[8] < -5e-4:
                    add(cp)
        # the arm may push a room door's leaf or lever aside; the base may not touch them
        for other in self.world.doors.bodies.values():
            for cp in p.getContactPoints(self.body, other, physicsClientId=c):
                arm_on_door = cp[3] in self._arm_links and cp[4] >= 0
                if not arm_on_door and cp[8] < -5e-4:
                    add(cp)
        return out

    def _blocked(self, before: dict[tuple[int, int, int], float] | None = None) -> bool:
        """A new penetrating contact, or one deeper than it was ``before`` the drive (a base
        that starts touching something, e.g. a door swung against it, may drive away)."""
        before = before or {}
        return any(depth < before.get(key, 0.0) - 5e-4 for key, depth in self._contacts().items())

    def move_base(self, target: BasePose, *, timeout_s: float = 30.0) -> bool:
        """Drive straight to ``target`` (holonomic); False if blocked by the kitchen or too slow.

        On False the base stops where it was blocked.
        """
        start = self.base_pose().as_array()
        goal = target.as_array()
        d_yaw = math.atan2(math.sin(goal[2] - start[2]), math.cos(goal[2] - start[2]))
        distance = float(np.hypot(*(goal[:2] - start[:2])))
        duration = max(distance / BASE_SPEED_M_S, abs(d_yaw) / BASE_YAW_RATE_RAD_S, 1e-6)
        n = max(1, math.ceil(duration / self.world.time_step_s))
        t0 = self.now()
        touching = self._contacts()
        for i in range(1, n + 1):
            s = i / n
            self._base_target = np.array(
                [
                    start[0] + s * (goal[0] - start[0]),
                    start[1] + s * (goal[1] - start[1]),
                    start[2] + s * d_yaw,
                ]
            )
            self._hold_actuators()
            self._substep()
            if self._blocked(touching):
                return self._stop_base()
            if self.now() - t0 > timeout_s:
                return self._stop_base()
        self._run(0.1)
        return bool(np.allclose(self.base_pose().as_array()[:2], goal[:2], atol=0.01))

    def reset_base(self, pose: BasePose) -> None:
        """Teleport the base to ``pose`` (evaluation and tests only; not part of ``Robot``)."""
        c = self.world.client
        for j, v in zip(self._base, pose.as_array(), strict=True):
            p.resetJointState(self.body, j, float(v), 0.0, physicsClientId=c)
        self._base_target = pose.as_array()
        self._hold_actuators()

    def _stop_base(self) -> bool:
        states = p.getJointStates(self.body, self._base, physicsClientId=self.world.client)
        here = np.array([s[0] for s in states])
        self._base_target = here
        self._hold_actuators()
        self._run(0.1)
        return False

    def torso_height(self) -> float:
        """Torso lift above its lowest position, metres."""
        return float(p.getJointState(self.body, self._torso, physicsClientId=self.world.client)[0])

    def set_torso_height(self, height_m: float) -> None:
        """Move the torso lift to ``height_m`` (clipped to its travel) and wait until there."""
        if not math.isfinite(height_m):
            raise InvalidInputError(f"torso height must be finite (got {height_m})")
        self._torso_target = float(np.clip(height_m, 0.0, GEOMETRY.torso_travel))
        self._hold_actuators()
        for _ in range(int(10.0 / self.world.time_step_s)):
            self._substep()
            if abs(self.torso_height() - self._torso_target) < 1e-4:
                break
        self._run(0.05)

    # arm ------------------------------------------------------------------------------------------------
    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        """The Panda's seven joints."""
        return ARM_JOINT_NAMES

    def arm_joint_limits(self) -> tuple[FloatArray, FloatArray]:
        """Lower and upper arm joint limits, radians."""
        return ARM_LOWER.copy(), ARM_UPPER.copy()

    def arm_torque_limits(self) -> FloatArray:
        """(7,) torque limits of the current strength profile, N m."""
        return np.array(self.strength.arm_torque_limits)

    def arm_state(self) -> JointState:
        """Arm joint positions, velocities and the torques last commanded."""
        states = p.getJointStates(self.body, self._arm, physicsClientId=self.world.client)
        return JointState(
            positions=np.array([s[0] for s in states]),
            velocities=np.array([s[1] for s in states]),
            efforts=self._last_tau.copy(),
        )

    def X_base_arm(self) -> Pose:
        """Pose of the arm's mount (``panda_link0``) in the base frame at the current torso."""
        g = GEOMETRY
        return Pose(
            np.array(g.torso_origin)
            + np.array(g.arm_mount)
            + np.array([0.0, 0.0, self.torso_height()])
        )

    def _kin_set(self, q: FloatArray) -> None:
        for j, v in zip(self._kin_arm, q, strict=True):
            p.resetJointState(self._kin_body, j, float(v), physicsClientId=self._kin)

    def _kin_tcp_pose(self) -> Pose:
        st = p.getLinkState(
            self._kin_body, self._kin_tcp, computeForwardKinematics=True, physicsClientId=self._kin
        )
        return Pose(np.array(st[4]), np.array(st[5]))

    def forward_kinematics(self, q: FloatArray | None = None) -> Pose:
        """``X_base_gripper`` at ``q`` (default: the current joints) and the current torso."""
        q_arr = self.arm_state().positions if q is None else readonly(q, (7,), name="q")
        self._kin_set(q_arr)
        return self.X_base_arm() @ self._kin_tcp_pose()

    def _pose_error(self, target: Pose) -> tuple[FloatArray, float, float]:
        now = self._kin_tcp_pose()
        dp = target.position - now.position
        dr = (target.rotation * now.rotation.inv()).as_rotvec()
        return np.concatenate([dp, dr]), float(np.linalg.norm(dp)), float(np.linalg.norm(dr))

    def _refine(
        self, target: Pose, q: FloatArray, iterations: int = 60
    ) -> tuple[FloatArray, float, float]:
        """Damped least squares on the kinematic model, within the joint limits."""
        self._kin_set(q)
        err, e_pos, e_rot = self._pose_error(target)
        for _ in range(iterations):
            if e_pos < IK_POSITION_TOLERANCE_M * 0.2 and e_rot < IK_ORIENTATION_TOLERANCE_RAD * 0.2:
                break
            lin, ang = p.calculateJacobian(
                self._kin_body,
                self._kin_tcp,
                [0.0, 0.0, 0.0],
                q.tolist(),
                [0.0] * 7,
                [0.0] * 7,
                physicsClientId=self._kin,
            )
            J = np.vstack([np.asarray(lin), np.asarray(ang)])
            lam = 0.01
            dq = J.T @ np.linalg.solve(J @ J.T + lam * lam * np.eye(6), err)
            q = np.clip(q + dq, ARM_LOWER, ARM_UPPER)
            self._kin_set(q)
            err, e_pos, e_rot = self._pose_error(target)
        return q, e_pos, e_rot

    def inverse_kinematics(
        self, X_base_gripper: Pose, *, q_seed: FloatArray | None = None
    ) -> FloatArray | None:
        """Arm joints reaching ``X_base_gripper`` within 1 mm and 0.01 rad, or None.

        Seeds: ``q_seed`` (default: the current joints), three fixed perturbations of it, the
        home pose, four forward-pointing postures, then ten fixed pseudo-random ones. Runs
        on a separate kinematic model; the simulation is untouched.
        """
        target = self.X_base_arm().inverse() @ X_base_gripper
        if np.linalg.norm(target.position - SHOULDER_IN_ARM) > MAX_REACH_M:
            return None  # beyond the sum of the link lengths: no seed can help
        seed0 = (
            self.arm_state().positions if q_seed is None else readonly(q_seed, (7,), name="q_seed")
        )
        rng = np.random.default_rng(20240611)
        near = [
            np.clip(seed0 + rng.normal(0.0, 0.25, 7), ARM_LOWER, ARM_UPPER)
            for _ in range(IK_NEAR_SEEDS)
        ]
        seeds = [np.array(seed0), *near, ARM_HOME.copy(), *IK_SEEDS] + [
            rng.uniform(ARM_LOWER, ARM_UPPER) for _ in range(IK_RANDOM_SEEDS)
        ]
        ranges = (ARM_UPPER - ARM_LOWER).tolist()
        for seed in seeds:
            self._kin_set(seed)
            q = np.asarray(
                p.calculateInverseKinematics(
                    self._kin_body,
                    self._kin_tcp,
                    target.position.tolist(),
                    target.quaternion.tolist(),
                    lowerLimits=ARM_LOWER.tolist(),
                    upperLimits=ARM_UPPER.tolist(),
                    jointRanges=ranges,
                    restPoses=seed.tolist(),
                    maxNumIterations=200,
                    residualThreshold=1e-6,
                    physicsClientId=self._kin,
                )
            )[:7]
            q = np.clip(q, ARM_LOWER, ARM_UPPER)
            q, e_pos, e_rot = self._refine(target, q, iterations=30)
            if e_pos <= IK_POSITION_TOLERANCE_M and e_rot <= IK_ORIENTATION_TOLERANCE_RAD:
                return q
        return None

    def command_arm(
        self, q_equilibrium: FloatArray, *, stiffness: FloatArray, damping: FloatArray
    ) -> None:
        """Hold joint-space impedance around ``q_equilibrium`` until the next command.

        ``tau = stiffness (q_eq - q) - damping dq + gravity(q)``, clipped to the strength
        profile's torque limits every physics step.
        """
        q_eq = readonly(q_equilibrium, (7,), name="q_equilibrium")
        k = readonly(np.broadcast_to(stiffness, (7,)), (7,), name="stiffness")
        d = readonly(np.broadcast_to(damping, (7,)), (7,), name="damping")
        if np.any(k < 0) or np.any(d < 0):
            raise InvalidInputError(
                f"stiffness and damping must be >= 0 (got {k.tolist()}, {d.tolist()})"
            )
        self._q_eq, self._stiffness, self._damping = np.array(q_eq), np.array(k), np.array(d)

    # gripper and wrist ------------------------------------------------------------------------------
    def gripper_width(self) -> float:
        """Distance between the finger pads, metres."""
        states = p.getJointStates(self.body, self._fingers, physicsClientId=self.world.client)
        return float(states[0][0] + states[1][0])

    def _settle_fingers(self, timeout_s: float) -> None:
        steps = 0
        still = 0
        while steps * self.world.time_step_s < timeout_s:
            self._substep()
            steps += 1
            v = [
                s[1]
                for s in p.getJointStates(
                    self.body, self._fingers, physicsClientId=self.world.client
                )
            ]
            still = still + 1 if max(abs(x) for x in v) < 2e-3 else 0
            if still * self.world.time_step_s >= 0.05:
                break

    def open_gripper(self, width_m: float | None = None) -> None:
        """Open to ``width_m`` (default: fully, 0.08 m) and wait until still."""
        target = 2 * FINGER_TRAVEL_M if width_m is None else float(width_m)
        if not 0.0 <= target <= 2 * FINGER_TRAVEL_M:
            raise InvalidInputError(f"gripper width must lie in [0, 0.08] m (got {width_m})")
        c = self.world.client
        self._finger_force = 20.0
        for _ in range(int(2.0 / self.world.time_step_s)):
            err = target / 2 - np.array(
                [s[0] for s in p.getJointStates(self.body, self._fingers, physicsClientId=c)]
            )
            if np.all(np.abs(err) < 5e-4):
                break
            self._finger_velocity = 0.0
            p.setJointMotorControlArray(
                self.body,
                self._fingers,
                p.VELOCITY_CONTROL,
                targetVelocities=np.clip(err * 20.0, -0.1, 0.1).tolist(),
                forces=[20.0, 20.0],
                physicsClientId=c,
            )
            self._substep()
        self._finger_velocity = 0.0
        self._hold_actuators()
        self._settle_fingers(0.3)

    def close_gripper(self, *, force_n: float) -> None:
        """Close with at most ``force_n`` (clipped to the profile's limit) and wait until still."""
        if not (math.isfinite(force_n) and force_n > 0.0):
            raise InvalidInputError(f"force_n must be a positive force in newtons (got {force_n})")
        self._finger_force = float(min(force_n, self.strength.max_grip_force_n))
        self._finger_velocity = -0.05
        self._hold_actuators()
        self._settle_fingers(2.0)

    def grip_force(self) -> float:
        """The grip force limit now in effect, newtons."""
        return self._finger_force

    def wrist_wrench(self) -> Wrench:
        """Force/torque the environment exerts on the gripper: gripper frame, torque about the TCP.

        Summed from the contact forces on the hand and fingers (an ideal, tared wrist
        sensor). PyBullet's joint reaction sensor is not used: it misses the finger motors'
        and the finger gear's constraint forces, so it under-reports the grip direction.
        """
        c = self.world.client
        st = p.getLinkState(self.body, self._tcp, computeForwardKinematics=True, physicsClientId=c)
        X_world_tcp = Pose(np.array(st[4]), np.array(st[5]))
        force = np.zeros(3)
        torque = np.zeros(3)
        for link in self._gripper_links:
            for cp in p.getContactPoints(bodyA=self.body, linkIndexA=link, physicsClientId=c):
                # Normal on B points towards A; friction as reported acts on B.
                f = cp[9] * np.array(cp[7]) - cp[10] * np.array(cp[11]) - cp[12] * np.array(cp[13])
                force += f
                torque += np.cross(np.array(cp[5]) - X_world_tcp.position, f)
        R = X_world_tcp.rotation_matrix()
        return Wrench(force=R.T @ force, torque=R.T @ torque, frame="gripper")

    # head camera ------------------------------------------------------------------------------------
    def X_world_camera(self) -> Pose:
        """Pose of the camera's optical frame in the world, now."""
        st = p.getLinkState(
            self.body,
            self._head_link,
            computeForwardKinematics=True,
            physicsClientId=self.world.client,
        )
        X_world_head = Pose(np.array(st[4]), np.array(st[5]))
        X_head_camera = Pose.from_matrix(_matrix(R_LINK_OPTICAL, GEOMETRY.camera_offset))
        return X_world_head @ X_head_camera

    def point_head(self, target_world: FloatArray) -> None:
        """Pan and tilt so the camera looks at ``target_world`` (3,), metres; waits until there."""
        target = readonly(target_world, (3,), name="target_world")
        c = self.world.client
        st = p.getLinkState(
            self.body, self._links["torso_link"], computeForwardKinematics=True, physicsClientId=c
        )
        X_world_torso = Pose(np.array(st[4]), np.array(st[5]))
        local = X_world_torso.inverse().transform_points([target])[0] - np.array(
            GEOMETRY.head_origin
        )
        pan = math.atan2(local[1], local[0])
        tilt = math.atan2(-(local[2] - GEOMETRY.camera_offset[2]), math.hypot(local[0], local[1]))
        self._head_target = np.array([np.clip(pan, -2.8, 2.8), np.clip(tilt, -0.9, 1.3)])
        self._hold_actuators()
        for _ in range(int(3.0 / self.world.time_step_s)):
            self._substep()
            now = np.array(
                [s[0] for s in p.getJointStates(self.body, self._head, physicsClientId=c)]
            )
            if np.all(np.abs(now - self._head_target) < 2e-3):
                break

    def head_angles(self) -> tuple[float, float]:
        """Current head pan and tilt, radians."""
        states = p.getJointStates(self.body, self._head, physicsClientId=self.world.client)
        return float(states[0][0]), float(states[1][0])

    def intrinsics(self, *, low_res: bool = False) -> CameraIntrinsics:
        """The camera model of either mode."""
        return KINECT_QVGA if low_res else KINECT_VGA

    @property
    def renderer(self) -> str:
        """``"egl"`` or ``"tiny"``: the renderer in use."""
        return self._renderer

    def render(
        self, *, low_res: bool = False
    ) -> tuple[RGBDFrame, FloatArray, npt.NDArray[np.int32]]:
        """The frame, plus the exact depth (H, W) metres and the segmentation (evaluation only).

        Segmentation values are ``body + ((link + 1) << 24)``, -1 for background.
        """
        k = self.intrinsics(low_res=low_res)
        X = self.X_world_camera()
        rgb, depth, seg = render(self.world.client, k, X, self._renderer)
        body = seg & ((1 << 24) - 1)
        link = (seg >> 24) - 1
        specular = (
            np.isin(body, list(self.world.specular_handles)) & (link == HANDLE_LINK) & (seg >= 0)
        )
        if self.config.camera_noise:
            noisy = spoil_depth(depth, specular, k, self._rng)
        else:
            noisy = spoil_depth(depth, specular, k, _NoNoise())  # type: ignore[arg-type]
        frame = RGBDFrame(
            rgb=rgb, depth_m=noisy, intrinsics=k, X_world_camera=X, stamp_s=self.now()
        )
        return frame, depth, seg

    def capture(self, *, low_res: bool = False) -> RGBDFrame:
        """One RGB-D frame with the sensor's noise and missing returns."""
        return self.render(low_res=low_res)[0]

    # fault injection and supervision --------------------------------------------------------------
    def add_step_hook(self, hook: Callable[[SimRobot], None]) -> None:
        """Call ``hook(robot)`` after every physics step until ``remove_step_hook``.

        For fault injection (``robot_iface.sim._faults``, tests and evaluation) and for
        supervision (a served task's ``TaskRobot`` checks for a cancel on every step). An
        exception the hook raises ends the robot call in progress (a drive, a gripper
        close, ``step``) after that physics step; the robot keeps its current targets.
        """
        if not callable(hook):
            raise InvalidInputError(f"a step hook must be callable (got {hook!r})")
        self._step_hooks.append(hook)

    def remove_step_hook(self, hook: Callable[[SimRobot], None]) -> None:
        """Stop calling ``hook`` (no error if it is not installed)."""
        with contextlib.suppress(ValueError):
            self._step_hooks.remove(hook)

    def arm_errors(self) -> dict[str, str]:
        """Errors the arm's joint drivers report now, ``{joint name: message}``; empty on a
        healthy arm. A real arm's driver reports such flags (a joint that stopped
        following, a motor or encoder error); here only an injected fault raises one."""
        return dict(self._arm_errors)

    # lifetime ---------------------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect both PyBullet clients."""
        if self._closed:
            return
        self._closed = True
        if self._kin >= 0:
            with contextlib.suppress(p.error):
                p.disconnect(physicsClientId=self._kin)
        self.world.close()

    def __enter__(self) -> SimRobot:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class _NoNoise:
    """Stands in for a generator when camera noise is off."""

    def standard_normal(self, shape: tuple[int, ...]) -> FloatArray:
        return np.zeros(shape)


def _matrix(rotation: FloatArray, translation: tuple[float, float, float]) -> FloatArray:
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = translation
    return m
