"""A cancel interrupts a blocking call of the simulated robot (a drive, a torso move, a
gripper close waiting on the grasp, a long ``step``) after the physics step it is in, and
the safe stop then holds the base and the torso where they were."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from robot_iface.robot import BasePose
from robot_iface.service import TaskCancelled, TaskRobot

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def raw() -> Iterator[Any]:
    from robot_iface.sim import SimConfig, SimRobot

    robot = SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny", robot_id="r1"))
    try:
        yield robot
    finally:
        robot.close()


class Trigger:
    """A step hook that sets ``event`` once ``after_s`` of robot time have passed."""

    def __init__(self, robot: Any, after_s: float) -> None:
        self.event = threading.Event()
        self.t_fire = robot.now() + after_s
        self.fired_at: float | None = None

    def __call__(self, robot: Any) -> None:
        if self.fired_at is None and robot.now() >= self.t_fire:
            self.fired_at = robot.now()
            self.event.set()


CALLS: dict[str, tuple[Callable[[TaskRobot], Any], float]] = {
    # name: (the call, how long it takes uninterrupted, robot seconds at least)
    "move_base": (lambda r: r.move_base(BasePose(0.457, 1.98, 1.327)), 2.5),
    "set_torso_height": (lambda r: r.set_torso_height(0.45), 1.5),
    "close_gripper": (lambda r: r.close_gripper(force_n=40.0), 0.5),
    "step": (lambda r: r.step(3.0), 3.0),
}


@pytest.mark.parametrize("name", list(CALLS))
def test_a_cancel_interrupts_a_blocking_call_after_its_physics_step(raw: Any, name: str) -> None:
    call, duration = CALLS[name]
    raw.open_gripper()
    raw.set_torso_height(0.2)
    trigger = Trigger(raw, 0.1)
    raw.add_step_hook(trigger)  # runs before the TaskRobot's own hook, in the same step
    robot = TaskRobot(raw, should_stop=trigger.event.is_set)
    t0 = raw.now()
    try:
        with pytest.raises(TaskCancelled) as err:
            call(robot)
    finally:
        raw.remove_step_hook(trigger)
    assert trigger.fired_at is not None
    # raised in the very physics step the cancel arrived in, long before the call's end
    assert err.value.stamp_s == pytest.approx(trigger.fired_at, abs=1e-9)
    assert err.value.command == f"{name} (physics step)", err.value.command
    assert raw.now() - t0 < 0.2 < duration
    base, torso, width = raw.base_pose().as_array(), raw.torso_height(), raw.gripper_width()
    robot.safe_stop()
    # the drive and the lift stop where they were cut; the gripper is open
    assert np.allclose(raw.base_pose().as_array()[:2], base[:2], atol=0.03)
    assert abs(raw.torso_height() - torso) < 0.01, (raw.torso_height(), torso)
    assert raw.gripper_width() > 0.07 and (name != "close_gripper" or width > 0.02)
    # once the task is over (close) the robot steps freely again
    robot.close()
    raw.step(0.05)
    robot.close()  # idempotent
