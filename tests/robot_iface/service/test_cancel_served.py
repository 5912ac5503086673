"""Cancelling a served simulated task over zenoh in the middle of a base drive and in the
middle of a planned arm move: the task stops in the physics step the cancel arrived in, the
robot is left safe, the episode says where it stopped.

The instant is chosen by a step hook in the robot's thread (``Trigger``): when the robot is
driving (or moving its arm) it pauses the physics until the test has sent the cancel over
zenoh and got its reply, so the stop point is deterministic and every wait is bounded.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from robot_iface._cli_demo import object_iri
from tests.robot_iface.service.served_sim import ServedSim

pytestmark = [pytest.mark.net, pytest.mark.sim]

OBJECT = object_iri("kitchen1/drawer_top_left")


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServedSim]:
    s = ServedSim(tmp_path_factory.mktemp("served"))
    try:
        yield s
    finally:
        s.close()


class Trigger:
    """A step hook: the first time ``when(robot, task_robot)`` holds, note the robot's state,
    then hold the physics until ``go`` is set (the cancel has been sent)."""

    def __init__(self, served: ServedSim, when: Callable[[Any, Any], bool]) -> None:
        self.served = served
        self.when = when
        self.fired = threading.Event()
        self.go = threading.Event()
        self.state: dict[str, Any] = {}

    def __call__(self, raw: Any) -> None:
        tr = self.served.executor.task_robot
        if self.fired.is_set() or tr is None or tr.cancelled is not None:
            return
        if self.when(raw, tr):
            self.state = {
                "time": raw.now(),
                "base": raw.base_pose().as_array(),
                "dq": float(np.max(np.abs(raw.arm_state().velocities))),
                "command": tr.command,
            }
            self.fired.set()
            assert self.go.wait(60), "the test never sent the cancel"


def _run_and_cancel(served: ServedSim, trigger: Trigger) -> tuple[dict[str, Any], float]:
    served.in_robot(lambda raw: raw.add_step_hook(trigger))
    try:
        acc = served.client.task(served.robot_id, {"action": "explore", "object": OBJECT})
        assert acc["status"] == "accepted", acc
        assert trigger.fired.wait(600), served.client.status(served.robot_id, acc["task"])
        reply = served.client.cancel(served.robot_id, acc["task"])
        assert reply["status"] == "running", reply
        t_cancel = time.monotonic()
        trigger.go.set()
        final = served.client.wait(served.robot_id, acc["task"], timeout_s=300)
        return final, time.monotonic() - t_cancel
    finally:
        trigger.go.set()
        served.in_robot(lambda raw: raw.remove_step_hook(trigger))


def _check_safe(served: ServedSim, trigger: Trigger, final: dict[str, Any], where: str) -> None:
    assert final["status"] == "cancelled", final
    # stopped in the very physics step the cancel arrived in, inside the call in progress
    assert f"stopped at {where} (physics step)" in final["message"], final["message"]
    tr = served.executor.task_robot
    assert tr.cancelled is not None and tr.cancelled.stamp_s == pytest.approx(
        trigger.state["time"], abs=1e-9
    )

    def state(raw: Any) -> dict[str, Any]:
        return {
            "base": raw.base_pose().as_array(),
            "q": raw.arm_state().positions.copy(),
            "dq": float(np.max(np.abs(raw.arm_state().velocities))),
            "width": raw.gripper_width(),
            "force": float(np.linalg.norm(raw.wrist_wrench().force)),
        }

    after = served.in_robot(state)
    # safe: the base held where the cancel found it, gripper open, no contact, arm back
    # where the task started and still
    assert np.allclose(after["base"][:2], trigger.state["base"][:2], atol=0.03), (
        after["base"],
        trigger.state["base"],
    )
    assert after["width"] > 0.07 and after["force"] < 1.0, after
    assert np.max(np.abs(after["q"] - tr.q_start)) < 0.15, after["q"] - tr.q_start
    assert after["dq"] < 0.2, after
    ep = {e.iri: e for e in served.map.episodes(OBJECT)}[final["episode"]]
    assert ep.outcome == "cancelled" and ep.failure_mode is None and ep.action == "explore"
    assert ep.note is not None and "safe stop: gripper opened" in ep.note
    assert served.map.validate() == []


def test_cancel_during_a_base_drive_stops_the_drive(served: ServedSim) -> None:
    start = served.in_robot(lambda raw: raw.base_pose().as_array())

    def driving(raw: Any, tr: Any) -> bool:
        moved = float(np.linalg.norm(raw.base_pose().as_array()[:2] - start[:2]))
        return bool(tr.command == "move_base" and moved >= 0.15)

    trigger = Trigger(served, driving)
    final, waited = _run_and_cancel(served, trigger)
    _check_safe(served, trigger, final, "move_base")
    # the drive did not go on after the cancel (it was headed about 1 m away)
    end = served.in_robot(lambda raw: raw.base_pose().as_array())
    assert np.linalg.norm(end[:2] - start[:2]) < 0.15 + 0.05
    assert waited < 180, waited  # the safe stop (a planned retract) is bounded too


def test_cancel_during_a_planned_arm_move_stops_the_move(served: ServedSim) -> None:
    start = served.in_robot(lambda raw: raw.base_pose().as_array())
    last = {"base": start}

    def arm_moving(raw: Any, tr: Any) -> bool:
        base = raw.base_pose().as_array()
        still = float(np.linalg.norm(base[:2] - last["base"][:2])) < 1e-4
        last["base"] = base
        placed = float(np.linalg.norm(base[:2] - start[:2])) > 0.3  # after the drive
        fast = float(np.max(np.abs(raw.arm_state().velocities))) > 0.3
        return bool(
            tr.command == "step" and placed and still and fast and raw.gripper_width() > 0.07
        )

    trigger = Trigger(served, arm_moving)
    final, waited = _run_and_cancel(served, trigger)
    assert trigger.state["dq"] > 0.3 and trigger.state["command"] == "step"
    _check_safe(served, trigger, final, "step")
    assert waited < 180, waited
    # both cancelled tasks left an episode each; the robot serves the next task
    assert sum(e.outcome == "cancelled" for e in served.map.episodes(OBJECT)) == 2


def test_the_robot_state_kept_coming_after_the_cancels(served: ServedSim) -> None:
    got = threading.Event()
    sub = served.client.session.declare_subscriber(
        f"artimap/robot/{served.robot_id}/state", lambda _s: got.set()
    )
    try:
        assert got.wait(10)
    finally:
        sub.undeclare()  # type: ignore[no-untyped-call]
