"""The robot a served task runs on: cancellable between control cycles, and recorded.

``TaskRobot`` wraps any ``Robot``. The skills run on it unchanged. Once its ``should_stop``
callable turns true (a ``cancel`` request), the next motion command (``step``,
``command_arm``, ``move_base``, ``set_torso_height``, ``open_gripper``, ``close_gripper``,
``point_head``) raises ``TaskCancelled``; the executor catches it and calls
``TaskRobot.safe_stop``, which drives the robot (no longer cancellable) to the skills' safe
state: gripper open, hand backed off, arm retracted to where the task started, base still.

While a recorder is attached, every ``step`` logs the pulling force (the norm of the wrist
force, newtons) and, less often, a low-resolution camera frame (RGB, depth and the point
cloud in the world frame, subsampled), each at a bounded rate in
robot time and in wall time (so a simulator running faster than real time does not flood
the recording).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from articulation import FloatArray, Pose
from robot_iface.robot import BasePose, JointState, RGBDFrame, Wrench

__all__ = ["TaskCancelled", "TaskRobot"]

#: Longest base drive (metres, radians) between two cancellation checks.
BASE_SEGMENT_M = 0.25
BASE_SEGMENT_RAD = 0.35
#: Most points of the camera's cloud logged with a frame (evenly subsampled).
MAX_CLOUD_POINTS = 5000


class TaskCancelled(BaseException):
    """The task was asked to stop; raised by the next motion command of a ``TaskRobot``.

    A ``BaseException`` so that the skills' broad ``except Exception`` handlers do not
    swallow it: it unwinds to the task executor, which stops the robot safely.
    """

    def __init__(self, command: str, cycle: int) -> None:
        super().__init__(f"task cancelled at {command} (control cycle {cycle} of the task)")
        self.command = command
        self.cycle = cycle


class TaskRobot:
    """A ``Robot`` proxy for one task: cancellation between control cycles, force and camera
    frames to a recorder.

    Parameters
    ----------
    robot : the robot the task drives (any ``Robot``; other attributes are passed through).
    should_stop : polled before every motion command; once true the command raises
        ``TaskCancelled``.
    recorder : a ``robot_iface.viz.Recorder`` (or None): force and camera are logged there.
    force_hz : most pulling-force samples per second (robot time and wall time).
    camera_hz : most camera frames per second (robot time and wall time); 0 turns them off.
    """

    def __init__(
        self,
        robot: Any,
        *,
        should_stop: Callable[[], bool] | None = None,
        recorder: Any = None,
        force_hz: float = 20.0,
        camera_hz: float = 0.5,
    ) -> None:
        if not (math.isfinite(force_hz) and force_hz > 0):
            raise ValueError(f"force_hz must be a positive rate, Hz (got {force_hz})")
        if not (math.isfinite(camera_hz) and camera_hz >= 0):
            raise ValueError(f"camera_hz must be a rate >= 0, Hz (got {camera_hz})")
        self._robot = robot
        self._should_stop = should_stop or (lambda: False)
        self._recorder = recorder if getattr(recorder, "enabled", False) else None
        self._force_dt = 1.0 / force_hz
        self._camera_dt = 1.0 / camera_hz if camera_hz > 0 else math.inf
        self._last_force = (-math.inf, -math.inf)  # (robot time, wall time)
        self._last_camera = (-math.inf, -math.inf)
        self._stopping = False  # True while the safe stop runs: commands pass through
        #: control cycles (``step`` calls) run so far
        self.cycles = 0
        #: the ``TaskCancelled`` raised, if any
        self.cancelled: TaskCancelled | None = None
        #: samples logged to the recorder: force values and camera frames
        self.forces_logged = 0
        self.frames_logged = 0
        self.q_start: FloatArray = np.asarray(robot.arm_state().positions, dtype=np.float64).copy()

    # cancellation ---------------------------------------------------------------------------
    def _check(self, command: str) -> None:
        if self._stopping:
            return
        if self.cancelled is not None or self._should_stop():
            self.cancelled = TaskCancelled(command, self.cycles)
            raise self.cancelled

    def safe_stop(self, q_home: FloatArray | None = None, *, world: Any = None) -> None:
        """Drive to the safe state (``Motion.safe_stop``): gripper open, hand backed off
        along its approach axis, arm back at ``q_home`` (default: where the task started),
        base still. Not cancellable."""
        from robot_iface.skills import Motion

        self._stopping = True
        try:
            motion = Motion(self, world=world, rng=np.random.default_rng(0))
            motion.safe_stop(self.q_start if q_home is None else q_home)
        finally:
            self._stopping = False

    # passed through -------------------------------------------------------------------------
    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._robot, name)

    @property
    def robot_id(self) -> str:
        return str(self._robot.robot_id)

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        return tuple(self._robot.arm_joint_names)

    def now(self) -> float:
        return float(self._robot.now())

    def base_pose(self) -> BasePose:
        pose: BasePose = self._robot.base_pose()
        return pose

    def torso_height(self) -> float:
        return float(self._robot.torso_height())

    def arm_joint_limits(self) -> tuple[FloatArray, FloatArray]:
        lo, hi = self._robot.arm_joint_limits()
        return lo, hi

    def arm_state(self) -> JointState:
        state: JointState = self._robot.arm_state()
        return state

    def forward_kinematics(self, q: FloatArray | None = None) -> Pose:
        pose: Pose = self._robot.forward_kinematics(q)
        return pose

    def inverse_kinematics(
        self, X_base_gripper: Pose, *, q_seed: FloatArray | None = None
    ) -> FloatArray | None:
        q: FloatArray | None = self._robot.inverse_kinematics(X_base_gripper, q_seed=q_seed)
        return q

    def gripper_width(self) -> float:
        return float(self._robot.gripper_width())

    def wrist_wrench(self) -> Wrench:
        wrench: Wrench = self._robot.wrist_wrench()
        return wrench

    def capture(self, *, low_res: bool = False) -> RGBDFrame:
        frame: RGBDFrame = self._robot.capture(low_res=low_res)
        return frame

    # motion commands (cancellable) ----------------------------------------------------------
    def step(self, dt_s: float) -> None:
        self._check("step")
        self._robot.step(dt_s)
        self.cycles += 1
        if self._recorder is not None:
            self._log()

    def command_arm(
        self, q_equilibrium: FloatArray, *, stiffness: FloatArray, damping: FloatArray
    ) -> None:
        self._check("command_arm")
        self._robot.command_arm(q_equilibrium, stiffness=stiffness, damping=damping)

    def move_base(self, target: BasePose, *, timeout_s: float = 30.0) -> bool:
        """Drive to ``target`` in segments of at most ``BASE_SEGMENT_M`` / ``BASE_SEGMENT_RAD``,
        checking for cancellation between them."""
        self._check("move_base")
        if self._stopping:
            return bool(self._robot.move_base(target, timeout_s=timeout_s))
        start = self.base_pose().as_array()
        goal = target.as_array()
        d_yaw = math.atan2(math.sin(goal[2] - start[2]), math.cos(goal[2] - start[2]))
        dist = float(np.hypot(*(goal[:2] - start[:2])))
        n = max(1, math.ceil(dist / BASE_SEGMENT_M), math.ceil(abs(d_yaw) / BASE_SEGMENT_RAD))
        t_end = time.monotonic() + timeout_s
        t_robot_end = self.now() + timeout_s
        ok = True
        for i in range(1, n + 1):
            s = i / n
            via = (
                target
                if i == n
                else BasePose(
                    start[0] + s * (goal[0] - start[0]),
                    start[1] + s * (goal[1] - start[1]),
                    start[2] + s * d_yaw,
                )
            )
            left = min(t_robot_end - self.now(), t_end - time.monotonic())
            if left <= 0:
                return False
            ok = bool(self._robot.move_base(via, timeout_s=left))
            if not ok:
                return False
            if i < n:
                self._check("move_base")
        return ok

    def set_torso_height(self, height_m: float) -> None:
        self._check("set_torso_height")
        self._robot.set_torso_height(height_m)

    def open_gripper(self, width_m: float | None = None) -> None:
        self._check("open_gripper")
        self._robot.open_gripper(width_m)

    def close_gripper(self, *, force_n: float) -> None:
        self._check("close_gripper")
        self._robot.close_gripper(force_n=force_n)

    def point_head(self, target_world: FloatArray) -> None:
        self._check("point_head")
        self._robot.point_head(target_world)

    # recording ------------------------------------------------------------------------------
    def _due(self, last: tuple[float, float], dt: float, now: float, wall: float) -> bool:
        return now - last[0] >= dt and wall - last[1] >= dt

    def _log(self) -> None:
        rec: Any = self._recorder
        now = self.now()
        wall = time.monotonic()
        force_due = self._due(self._last_force, self._force_dt, now, wall)
        camera_due = self._due(self._last_camera, self._camera_dt, now, wall)
        if not (force_due or camera_due):
            return
        # a recording must never stop a task
        with contextlib.suppress(Exception):
            rec.set_time(now)
            if force_due:
                self._last_force = (now, wall)
                force = float(np.linalg.norm(self._robot.wrist_wrench().force))
                rec.log_force(force)
                self.forces_logged += 1
            if camera_due:
                self._last_camera = (now, wall)
                frame = self._robot.capture(low_res=True)
                rec.log_camera(frame)
                cloud = frame.point_cloud()
                step = max(1, len(cloud) // MAX_CLOUD_POINTS)
                rec.log_cloud(cloud[::step])
                self.frames_logged += 1
