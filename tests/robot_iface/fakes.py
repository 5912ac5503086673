"""A kinematic double of the ``Robot`` protocol for unit tests of controllers and planners.

A 6-joint arm: a yaw joint and two pitch joints place the wrist centre (zero-length
spherical wrist, so the tool frame sits at the wrist centre), three wrist joints (z-y-z)
orient the tool. IK is analytic. The joints follow the impedance equilibrium with a
first-order lag and an optional constant bias (a load the PID must integrate away).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from articulation import FloatArray, Pose
from robot_iface.robot import BasePose, CameraIntrinsics, JointState, RGBDFrame, Wrench

SHOULDER = np.array([0.0, 0.0, 0.8])
L1, L2 = 0.5, 0.5


class KinematicRobot:
    def __init__(self, *, bias: FloatArray | None = None, lag: float = 20.0) -> None:
        self._q = np.array([0.0, 0.3, 1.2, 0.0, 1.0, 0.0])
        self._dq = np.zeros(6)
        self._q_eq = self._q.copy()
        self._t = 0.0
        self._base = BasePose(0.0, 0.0, 0.0)
        self._width = 0.08
        self.bias = np.zeros(6) if bias is None else np.asarray(bias, dtype=float)
        self.lag = lag
        self.commands = 0

    @property
    def robot_id(self) -> str:
        return "kinematic-double"

    def now(self) -> float:
        return self._t

    def step(self, dt_s: float) -> None:
        target = self._q_eq - self.bias
        alpha = min(1.0, self.lag * dt_s)
        new = self._q + alpha * (target - self._q)
        self._dq = (new - self._q) / dt_s
        self._q = np.clip(new, *self.arm_joint_limits())
        self._t += dt_s

    def base_pose(self) -> BasePose:
        return self._base

    def move_base(self, target: BasePose, *, timeout_s: float = 30.0) -> bool:
        self._base = target
        return True

    def torso_height(self) -> float:
        return 0.0

    def set_torso_height(self, height_m: float) -> None:
        pass

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        return tuple(f"j{i}" for i in range(6))

    def arm_joint_limits(self) -> tuple[FloatArray, FloatArray]:
        lo = np.array([-2.9, -1.5, 0.05, -3.1416, 0.0, -3.1416])
        hi = np.array([2.9, 1.5, 2.8, 3.1416, 3.1416, 3.1416])
        return lo, hi

    def arm_state(self) -> JointState:
        return JointState(self._q.copy(), self._dq.copy(), np.zeros(6))

    @staticmethod
    def _arm_rotation(q: FloatArray) -> Rotation:
        return Rotation.from_euler("z", q[0]) * Rotation.from_euler("y", q[1] + q[2])

    def forward_kinematics(self, q: FloatArray | None = None) -> Pose:
        q = self._q if q is None else np.asarray(q, dtype=float)
        r = L1 * np.sin(q[1]) + L2 * np.sin(q[1] + q[2])
        z = L1 * np.cos(q[1]) + L2 * np.cos(q[1] + q[2])
        pos = SHOULDER + np.array([r * np.cos(q[0]), r * np.sin(q[0]), z])
        rot = self._arm_rotation(q) * Rotation.from_euler("zyz", q[3:6])
        return Pose(pos, rot.as_quat())

    def inverse_kinematics(
        self, X_base_gripper: Pose, *, q_seed: FloatArray | None = None
    ) -> FloatArray | None:
        p = np.asarray(X_base_gripper.position) - SHOULDER
        yaw = float(np.arctan2(p[1], p[0]))
        r = float(np.hypot(p[0], p[1]))
        d2 = r * r + p[2] ** 2
        c2 = (d2 - L1 * L1 - L2 * L2) / (2 * L1 * L2)
        if abs(c2) > 1:
            return None
        q2 = float(np.arccos(c2))
        q1 = float(np.arctan2(r, p[2]) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2)))
        q = np.array([yaw, q1, q2, 0.0, 0.0, 0.0])
        wrist = self._arm_rotation(q).inv() * X_base_gripper.rotation
        # keep away from the wrist singularity (and scipy's gimbal-lock warning)
        if abs(wrist.as_matrix()[2, 2]) > np.cos(0.05):
            return None
        q[3:6] = wrist.as_euler("zyz")
        lo, hi = self.arm_joint_limits()
        if np.any(q < lo) or np.any(q > hi):
            return None
        return q

    def command_arm(
        self, q_equilibrium: FloatArray, *, stiffness: FloatArray, damping: FloatArray
    ) -> None:
        self._q_eq = np.asarray(q_equilibrium, dtype=float).copy()
        self.commands += 1

    def gripper_width(self) -> float:
        return self._width

    def open_gripper(self, width_m: float | None = None) -> None:
        self._width = 0.08 if width_m is None else width_m

    def close_gripper(self, *, force_n: float) -> None:
        self._width = 0.0

    def wrist_wrench(self) -> Wrench:
        return Wrench(np.zeros(3), np.zeros(3))

    def point_head(self, target_world: FloatArray) -> None:
        pass

    def capture(self, *, low_res: bool = False) -> RGBDFrame:
        intr = CameraIntrinsics(4, 3, 2.0, 2.0, 2.0, 1.5)
        return RGBDFrame(
            np.zeros((3, 4, 3), np.uint8),
            np.full((3, 4), np.nan, np.float32),
            intr,
            Pose.identity(),
        )
