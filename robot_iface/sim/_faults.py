"""Fault injection into the simulated robot: a test and evaluation facility.

A ``FaultInjector`` arms one fault on a ``SimRobot`` and fires it when its trigger holds,
checked after every physics step (``SimRobot.add_step_hook``), so a fault can strike in
the middle of any robot call of a running task. The faults change the physics or the
robot's own reports, never the skills: the skills and the task supervision must notice a
fault from what a real robot senses (gripper width, wrist force, joint encoders, the arm
driver's error flags), not from the injector.

Faults
------
``GraspLoss``  the part slips out of the gripper: the finger pads lose their friction (a
               greasy handle, worn pads). The fingers keep squeezing, so once the handle
               is gone the gripper closes: what a real robot sees of a lost grasp.
``JointFault`` an arm joint stops following: its brake holds it where it is, whatever is
               commanded, and (``report=True``) its driver reports an error in
               ``SimRobot.arm_errors()``, as a real arm's driver flags a faulted joint.

Triggers: simulated time since arming (``at_s``), or an object opened by at least some
amount (``opened``; metres or radians, read from the simulator's ground truth: the
injector is evaluation code, it may).

Example::

    with FaultInjector(robot, GraspLoss(), opened=("kitchen1/drawer_top_left", 0.05)):
        ...  # run the task; the grasp is lost once the drawer is 5 cm open

``clear`` (or leaving the ``with``) removes the fault and restores the robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import TracebackType
from typing import TYPE_CHECKING

import pybullet as p

from articulation.errors import InvalidInputError
from robot_iface.sim._urdf import ARM_JOINT_NAMES

if TYPE_CHECKING:
    from robot_iface.sim._robot import SimRobot

__all__ = ["Fault", "FaultInjector", "GraspLoss", "JointFault"]


@dataclass(frozen=True, slots=True, eq=False)
class GraspLoss:
    """The part slips out of the gripper: pad friction drops to ``friction`` (PyBullet's
    coefficient; the healthy pads have ``FINGER_FRICTION``) and stays there until cleared."""

    friction: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.friction) and self.friction >= 0.0):
            raise InvalidInputError(f"friction must be finite and >= 0 (got {self.friction})")


@dataclass(frozen=True, slots=True, eq=False)
class JointFault:
    """Arm joint ``joint`` (index 0-6 or its name) stops following: held where it is by its
    brake; with ``report`` its driver reports ``message`` in ``SimRobot.arm_errors()``."""

    joint: int | str = 3
    report: bool = True
    message: str = "joint stopped following: motor fault, brake engaged"

    def __post_init__(self) -> None:
        if isinstance(self.joint, str):
            if self.joint not in ARM_JOINT_NAMES:
                raise InvalidInputError(
                    f"joint must be one of {', '.join(ARM_JOINT_NAMES)} (got {self.joint!r})"
                )
        elif isinstance(self.joint, bool) or not 0 <= self.joint < len(ARM_JOINT_NAMES):
            raise InvalidInputError(f"joint must be an index 0-6 or a name (got {self.joint!r})")

    @property
    def index(self) -> int:
        """The joint's index in the arm, 0-6."""
        return ARM_JOINT_NAMES.index(self.joint) if isinstance(self.joint, str) else int(self.joint)

    @property
    def name(self) -> str:
        """The joint's name."""
        return ARM_JOINT_NAMES[self.index]


Fault = GraspLoss | JointFault


class FaultInjector:
    """Arms ``fault`` on ``robot``; fires it once the trigger holds (checked every physics
    step). A context manager; ``clear`` restores the robot.

    Parameters
    ----------
    robot : the simulated robot.
    fault : ``GraspLoss`` or ``JointFault``.
    at_s : fire this many simulated seconds after arming (0: at the next step).
    opened : ``(object_id, amount)``: fire once that object is open by at least
        ``amount`` (metres or radians from closed, ground truth).
    Exactly one of ``at_s`` and ``opened`` is given.

    Attributes
    ----------
    fired_at_s : simulated time the fault fired, or None.
    """

    def __init__(
        self,
        robot: SimRobot,
        fault: Fault,
        *,
        at_s: float | None = None,
        opened: tuple[str, float] | None = None,
    ) -> None:
        if not isinstance(fault, GraspLoss | JointFault):
            raise InvalidInputError(f"fault must be a GraspLoss or a JointFault (got {fault!r})")
        if (at_s is None) == (opened is None):
            raise InvalidInputError("give exactly one trigger: at_s or opened")
        if at_s is not None and not (math.isfinite(at_s) and at_s >= 0.0):
            raise InvalidInputError(f"at_s must be finite and >= 0, seconds (got {at_s})")
        if opened is not None:
            obj, amount = opened
            if obj not in robot.world.bodies:
                raise InvalidInputError(f"no articulated object {obj!r} in the simulated kitchen")
            if not (math.isfinite(amount) and amount > 0.0):
                raise InvalidInputError(f"the opened amount must be > 0 (got {amount})")
        self.robot = robot
        self.fault = fault
        self._t_fire = None if at_s is None else robot.now() + at_s
        self._opened = opened
        self.fired_at_s: float | None = None
        self._restore: list[tuple[str, int, float, float]] = []
        robot.add_step_hook(self._on_step)

    # trigger --------------------------------------------------------------------------------
    def _due(self, robot: SimRobot) -> bool:
        if self._t_fire is not None:
            return robot.now() >= self._t_fire
        assert self._opened is not None
        obj, amount = self._opened
        return abs(robot.world.opening(obj)) >= amount

    def _on_step(self, robot: SimRobot) -> None:
        if self.fired_at_s is None and self._due(robot):
            self._fire(robot)

    def _fire(self, robot: SimRobot) -> None:
        c = robot.world.client
        self.fired_at_s = robot.now()
        fault = self.fault
        if isinstance(fault, GraspLoss):
            for f in robot._fingers:
                old = p.getDynamicsInfo(robot.body, f, physicsClientId=c)[1]
                self._restore.append(("friction", f, float(old), 0.0))
                p.changeDynamics(robot.body, f, lateralFriction=fault.friction, physicsClientId=c)
            return
        j = robot._arm[fault.index]
        info = p.getJointInfo(robot.body, j, physicsClientId=c)
        self._restore.append(("limits", j, float(info[8]), float(info[9])))
        q = float(p.getJointState(robot.body, j, physicsClientId=c)[0])
        # the brake: both limits at the joint's position now
        p.changeDynamics(robot.body, j, jointLowerLimit=q, jointUpperLimit=q, physicsClientId=c)
        if fault.report:
            robot._arm_errors[fault.name] = fault.message

    # lifetime -------------------------------------------------------------------------------
    @property
    def fired(self) -> bool:
        """Whether the fault has struck."""
        return self.fired_at_s is not None

    def clear(self) -> None:
        """Remove the fault: disarm the trigger, restore friction, joint limits and errors."""
        robot = self.robot
        robot.remove_step_hook(self._on_step)
        c = robot.world.client
        for kind, link, a, b in reversed(self._restore):
            if kind == "friction":
                p.changeDynamics(robot.body, link, lateralFriction=a, physicsClientId=c)
            else:
                p.changeDynamics(
                    robot.body, link, jointLowerLimit=a, jointUpperLimit=b, physicsClientId=c
                )
        self._restore.clear()
        if isinstance(self.fault, JointFault):
            robot._arm_errors.pop(self.fault.name, None)

    def __enter__(self) -> FaultInjector:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.clear()
