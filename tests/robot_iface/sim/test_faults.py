"""Fault injection into the simulated robot (``robot_iface.sim._faults``): a grasp loss and a
joint fault fire on their trigger, change only the physics and the driver's report, and
are undone by ``clear``; the task supervision (``TaskRobot``) stops on a reported fault."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pybullet as p
import pytest

from articulation.errors import InvalidInputError
from robot_iface.service import RobotFault, TaskRobot
from robot_iface.sim import FaultInjector, GraspLoss, JointFault
from robot_iface.sim._robot import FINGER_FRICTION

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def raw() -> Iterator[Any]:
    from robot_iface.sim import SimConfig, SimRobot

    robot = SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny", robot_id="r1"))
    try:
        yield robot
    finally:
        robot.close()


def _pad_friction(robot: Any) -> list[float]:
    c = robot.world.client
    return [float(p.getDynamicsInfo(robot.body, f, physicsClientId=c)[1]) for f in robot._fingers]


def test_grasp_loss_fires_at_its_time_and_clear_restores_the_pads(raw: Any) -> None:
    assert _pad_friction(raw) == [FINGER_FRICTION, FINGER_FRICTION]
    with FaultInjector(raw, GraspLoss(), at_s=0.1) as inj:
        raw.step(0.05)
        assert not inj.fired and _pad_friction(raw) == [FINGER_FRICTION] * 2
        raw.step(0.1)
        assert inj.fired and inj.fired_at_s is not None
        assert _pad_friction(raw) == [0.0, 0.0]
        assert raw.arm_errors() == {}  # a slip is not a driver error: it must be sensed
    assert _pad_friction(raw) == [FINGER_FRICTION, FINGER_FRICTION]


def _command(raw: Any, q: np.ndarray) -> None:
    raw.command_arm(q, stiffness=np.full(7, 300.0), damping=np.full(7, 30.0))


def test_joint_fault_holds_its_joint_reports_it_and_clear_releases_it(raw: Any) -> None:
    q0 = raw.arm_state().positions.copy()
    fault = JointFault(joint="panda_joint4")
    with FaultInjector(raw, fault, at_s=0.0) as inj:
        goal = q0.copy()
        goal[1] += 0.3
        goal[3] += 0.5
        _command(raw, goal)
        raw.step(1.5)
        q = raw.arm_state().positions
        assert inj.fired
        assert abs(q[3] - q0[3]) < 2e-3, q - q0  # the faulted joint does not follow
        assert abs(q[1] - goal[1]) < 0.05, q - q0  # the others do
        assert raw.arm_errors() == {"panda_joint4": fault.message}
    assert raw.arm_errors() == {}
    raw.step(1.5)
    assert abs(raw.arm_state().positions[3] - goal[3]) < 0.05  # released: it follows again
    _command(raw, q0)
    raw.step(1.5)


def test_a_silent_joint_fault_reports_nothing(raw: Any) -> None:
    q0 = raw.arm_state().positions.copy()
    with FaultInjector(raw, JointFault(joint=1, report=False), at_s=0.0):
        goal = q0.copy()
        goal[1] += 0.3
        _command(raw, goal)
        raw.step(1.0)
        assert abs(raw.arm_state().positions[1] - q0[1]) < 2e-3
        assert raw.arm_errors() == {}
    _command(raw, q0)
    raw.step(1.0)


def test_the_opened_trigger_fires_once_the_object_is_open_that_far(raw: Any) -> None:
    obj = "kitchen1/drawer_top_left"
    with FaultInjector(raw, GraspLoss(), opened=(obj, 0.05)) as inj:
        raw.step(0.05)
        assert not inj.fired
        raw.world.set_opening(obj, 0.06)
        raw.step(0.01)
        assert inj.fired
    raw.world.set_opening(obj, 0.0)
    raw.step(0.05)


def test_a_reported_joint_fault_stops_a_task_and_the_arm_is_held_where_it_stopped(
    raw: Any,
) -> None:
    q0 = raw.arm_state().positions.copy()
    robot = TaskRobot(raw)
    goal = q0.copy()
    goal[0] += 0.4
    goal[3] += 0.4
    with FaultInjector(raw, JointFault(joint=3), at_s=0.3) as inj:
        robot.command_arm(goal, stiffness=np.full(7, 300.0), damping=np.full(7, 30.0))
        with pytest.raises(RobotFault) as err:
            robot.step(3.0)  # one long blocking call: stopped in the step the fault came
        assert inj.fired_at_s is not None
        # seen by the supervision at most one physics step after it struck
        assert err.value.stamp_s is not None
        assert 0.0 <= err.value.stamp_s - inj.fired_at_s <= raw.world.time_step_s + 1e-9
        assert err.value.errors == {"panda_joint4": JointFault().message}
        assert "step (physics step)" in str(err.value)
        assert robot.fault is err.value
        q_fault = raw.arm_state().positions.copy()
        robot.fault_stop()
        q = raw.arm_state().positions
        # the arm is not driven on: the faulted joint stays, the others come to rest near
        # where the fault stopped them (they were moving), and it is still
        assert abs(q[3] - q_fault[3]) < 2e-3
        assert np.max(np.abs(q - q_fault)) < 0.3, q - q_fault
        assert np.max(np.abs(raw.arm_state().velocities)) < 0.1
        assert raw.gripper_width() > 0.07
    robot.close()
    _command(raw, q0)
    raw.step(2.0)


@pytest.mark.parametrize(
    "make",
    [
        lambda r: JointFault(joint=7),
        lambda r: JointFault(joint="elbow"),
        lambda r: JointFault(joint=True),
        lambda r: GraspLoss(friction=-1.0),
        lambda r: GraspLoss(friction=float("nan")),
        lambda r: FaultInjector(r, GraspLoss()),
        lambda r: FaultInjector(r, GraspLoss(), at_s=1.0, opened=("kitchen1/drawer_top_left", 1)),
        lambda r: FaultInjector(r, GraspLoss(), at_s=-1.0),
        lambda r: FaultInjector(r, GraspLoss(), opened=("kitchen1/nothing", 0.1)),
        lambda r: FaultInjector(r, GraspLoss(), opened=("kitchen1/drawer_top_left", 0.0)),
        lambda r: FaultInjector(r, "grasp loss", at_s=1.0),  # type: ignore[arg-type]
        lambda r: r.add_step_hook(42),
    ],
)
def test_bad_fault_specs_are_refused(raw: Any, make: Any) -> None:
    with pytest.raises(InvalidInputError):
        make(raw)
