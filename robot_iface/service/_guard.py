"""The robot a served task runs on: cancellable on every physics step, supervised, recorded.

``TaskRobot`` wraps any ``Robot``. The skills run on it unchanged. Once its ``should_stop``
callable turns true (a ``cancel`` request), the task stops within a bounded time:

- on a robot that offers ``add_step_hook`` (the simulated one), the check runs after every
  physics step, so a call in progress (a base drive, a gripper close waiting on the grasp,
  a torso move, ``step``) is interrupted after the step it is in: ``TaskCancelled`` is
  raised out of it;
- on any robot, the next motion command (``step``, ``command_arm``, ``move_base``,
  ``set_torso_height``, ``open_gripper``, ``close_gripper``, ``point_head``) raises it,
  and base drives are split into segments of ``BASE_SEGMENT_M`` / ``BASE_SEGMENT_RAD``;
- work between robot calls (planning, perception) is not interrupted: the stop comes at
  its next robot call (``max_call_gap_s`` records the longest such stretch of a task).

The executor catches it and calls ``TaskRobot.safe_stop``, which drives the robot (no longer
cancellable) to the skills' safe state: base and torso held where they are, gripper open,
hand backed off, arm retracted to where the task started.

Supervision: a robot whose driver reports arm errors (``arm_errors()``, a ``{joint:
message}`` dict; the simulated robot reports injected joint faults there) is checked on
the same occasions; an error raises ``RobotFault``. The executor then stops the robot
without moving the faulted arm (``TaskRobot.fault_stop``: base and torso held, gripper
opened, arm held where it is) and records a ``failed`` episode.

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
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from articulation import FloatArray, Pose
from robot_iface.robot import BasePose, JointState, RGBDFrame, Wrench

__all__ = ["FAULT_FAILURE_MODE", "RobotFault", "TaskCancelled", "TaskRobot"]

#: Longest base drive (metres, radians) between two cancellation checks.
BASE_SEGMENT_M = 0.25
BASE_SEGMENT_RAD = 0.35
#: Most points of the camera's cloud logged with a frame (evenly subsampled).
MAX_CLOUD_POINTS = 5000
#: The failure mode of a task stopped by a robot fault (``am:RobotFault``); the episode's
#: note names the fault.
FAULT_FAILURE_MODE = "robot_fault"


class TaskCancelled(BaseException):
    """The task was asked to stop; raised by the next motion command of a ``TaskRobot``.

    A ``BaseException`` so that the skills' broad ``except Exception`` handlers do not
    swallow it: it unwinds to the task executor, which stops the robot safely.
    """

    def __init__(self, command: str, cycle: int, *, stamp_s: float | None = None) -> None:
        super().__init__(f"task cancelled at {command} (control cycle {cycle} of the task)")
        self.command = command
        self.cycle = cycle
        #: robot time when it was raised, seconds (None if unknown)
        self.stamp_s = stamp_s
        #: wall time (``time.monotonic``) when it was raised
        self.wall_s = time.monotonic()


class RobotFault(BaseException):
    """The robot's driver reported an arm error during a task (``Robot.arm_errors``).

    A ``BaseException`` like ``TaskCancelled``: it unwinds the skills to the executor,
    which stops the robot without moving the faulted arm.
    """

    def __init__(
        self, errors: dict[str, str], command: str, cycle: int, *, stamp_s: float | None = None
    ) -> None:
        said = "; ".join(f"{k}: {v}" for k, v in sorted(errors.items()))
        super().__init__(f"robot fault at {command} (control cycle {cycle}): {said}")
        self.errors = dict(errors)
        self.command = command
        self.cycle = cycle
        self.stamp_s = stamp_s
        self.wall_s = time.monotonic()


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
        #: the ``RobotFault`` raised, if any
        self.fault: RobotFault | None = None
        #: the motion command in progress (None between commands)
        self.command: str | None = None
        #: longest wall time between two checks of one task (robot calls, physics steps)
        self.max_call_gap_s = 0.0
        self._last_check = time.monotonic()
        self.q_start: FloatArray = np.asarray(robot.arm_state().positions, dtype=np.float64).copy()
        errors = getattr(robot, "arm_errors", None)
        self._arm_errors: Callable[[], dict[str, str]] | None = errors if callable(errors) else None
        # every physics step, on robots that offer it (the simulated one)
        self._hooked = False
        add = getattr(robot, "add_step_hook", None)
        if callable(add):
            add(self._on_physics_step)
            self._hooked = True

    def close(self) -> None:
        """Stop checking on every physics step (the task is over); idempotent."""
        if self._hooked:
            self._hooked = False
            with contextlib.suppress(Exception):
                self._robot.remove_step_hook(self._on_physics_step)

    # cancellation ---------------------------------------------------------------------------
    def _gap(self) -> None:
        now = time.monotonic()
        self.max_call_gap_s = max(self.max_call_gap_s, now - self._last_check)
        self._last_check = now

    def _stopped(self) -> None:
        """Raise the stop already raised, if any: the first one (where the task stopped)
        unwinds the skills even through their ``finally`` blocks' robot calls."""
        if self.fault is not None:
            raise self.fault
        if self.cancelled is not None:
            raise self.cancelled

    def _check(self, command: str) -> None:
        if self._stopping:
            return
        self._gap()
        self._stopped()
        if self._should_stop():
            self.cancelled = TaskCancelled(command, self.cycles, stamp_s=self._stamp())
            raise self.cancelled
        errors = self._arm_errors() if self._arm_errors is not None else None
        if errors:
            self.fault = RobotFault(errors, command, self.cycles, stamp_s=self._stamp())
            raise self.fault

    def _stamp(self) -> float | None:
        with contextlib.suppress(Exception):
            return float(self._robot.now())
        return None

    def _on_physics_step(self, raw: Any) -> None:
        """Called by the robot after each physics step (in the robot's own thread)."""
        if self._stopping or not self._hooked:
            return
        self._gap()
        self._stopped()
        command = f"{self.command or 'idle'} (physics step)"
        if self._should_stop():
            self.cancelled = TaskCancelled(command, self.cycles, stamp_s=float(raw.now()))
            raise self.cancelled
        errors = raw.arm_errors() if hasattr(raw, "arm_errors") else None
        if errors:
            self.fault = RobotFault(errors, command, self.cycles, stamp_s=float(raw.now()))
            raise self.fault

    @contextlib.contextmanager
    def _commanding(self, command: str) -> Iterator[None]:
        self._check(command)
        self.command = command
        try:
            yield
        finally:
            self.command = None

    def _hold_base_and_torso(self) -> None:
        """Stop the base and the torso where they are (a drive or lift may have been cut)."""
        with contextlib.suppress(Exception):
            self._robot.set_torso_height(float(self._robot.torso_height()))
        with contextlib.suppress(Exception):
            self._robot.move_base(self._robot.base_pose(), timeout_s=2.0)

    def fault_stop(self) -> None:
        """The safe state after a robot fault: base and torso held, the arm held where it
        is (a faulted arm is not moved), gripper opened. Not cancellable."""
        from robot_iface.skills import Motion

        self._stopping = True
        try:
            self._hold_base_and_torso()
            motion = Motion(self, rng=np.random.default_rng(0))
            motion.controller.reset()
            motion.controller.hold()
            self._robot.open_gripper()
            motion.released()
            motion.settle()
        finally:
            self._stopping = False

    def safe_stop(self, q_home: FloatArray | None = None, *, world: Any = None) -> None:
        """Drive to the safe state (``Motion.safe_stop``): base and torso held where they
        are, gripper open, hand backed off along its approach axis, arm back at ``q_home``
        (default: where the task started). Not cancellable."""
        from robot_iface.skills import Motion

        self._stopping = True
        try:
            self._hold_base_and_torso()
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

    def _read(self, name: str) -> None:
        """Reads stop a cancelled task too (planning between motions reads the robot)."""
        if self._stopping:
            return
        self._gap()
        self._stopped()
        if self._should_stop():
            self.cancelled = TaskCancelled(name, self.cycles, stamp_s=self._stamp())
            raise self.cancelled

    def now(self) -> float:
        return float(self._robot.now())

    def base_pose(self) -> BasePose:
        self._read("base_pose")
        pose: BasePose = self._robot.base_pose()
        return pose

    def torso_height(self) -> float:
        self._read("torso_height")
        return float(self._robot.torso_height())

    def arm_joint_limits(self) -> tuple[FloatArray, FloatArray]:
        lo, hi = self._robot.arm_joint_limits()
        return lo, hi

    def arm_state(self) -> JointState:
        self._read("arm_state")
        state: JointState = self._robot.arm_state()
        return state

    def forward_kinematics(self, q: FloatArray | None = None) -> Pose:
        self._read("forward_kinematics")
        pose: Pose = self._robot.forward_kinematics(q)
        return pose

    def inverse_kinematics(
        self, X_base_gripper: Pose, *, q_seed: FloatArray | None = None
    ) -> FloatArray | None:
        self._read("inverse_kinematics")
        q: FloatArray | None = self._robot.inverse_kinematics(X_base_gripper, q_seed=q_seed)
        return q

    def gripper_width(self) -> float:
        self._read("gripper_width")
        return float(self._robot.gripper_width())

    def wrist_wrench(self) -> Wrench:
        self._read("wrist_wrench")
        wrench: Wrench = self._robot.wrist_wrench()
        return wrench

    def capture(self, *, low_res: bool = False) -> RGBDFrame:
        self._read("capture")
        frame: RGBDFrame = self._robot.capture(low_res=low_res)
        return frame

    # motion commands (cancellable) ----------------------------------------------------------
    def step(self, dt_s: float) -> None:
        with self._commanding("step"):
            self._robot.step(dt_s)
        self.cycles += 1
        if self._recorder is not None:
            self._log()

    def command_arm(
        self, q_equilibrium: FloatArray, *, stiffness: FloatArray, damping: FloatArray
    ) -> None:
        with self._commanding("command_arm"):
            self._robot.command_arm(q_equilibrium, stiffness=stiffness, damping=damping)

    def move_base(self, target: BasePose, *, timeout_s: float = 30.0) -> bool:
        """Drive to ``target`` in segments of at most ``BASE_SEGMENT_M`` / ``BASE_SEGMENT_RAD``,
        checking for cancellation between them (and on every physics step if the robot
        offers step hooks)."""
        if self._stopping:
            return bool(self._robot.move_base(target, timeout_s=timeout_s))
        with self._commanding("move_base"):
            return self._drive(target, timeout_s)

    def _drive(self, target: BasePose, timeout_s: float) -> bool:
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
        with self._commanding("set_torso_height"):
            self._robot.set_torso_height(height_m)

    def open_gripper(self, width_m: float | None = None) -> None:
        with self._commanding("open_gripper"):
            self._robot.open_gripper(width_m)

    def close_gripper(self, *, force_n: float) -> None:
        with self._commanding("close_gripper"):
            self._robot.close_gripper(force_n=force_n)

    def point_head(self, target_world: FloatArray) -> None:
        with self._commanding("point_head"):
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
