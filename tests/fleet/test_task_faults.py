"""A served task that fails in the middle: a fault is injected into the simulated robot
while it pulls a drawer open (``robot_iface.sim._faults``), and the task must notice it
from what the robot senses, stop safely, end ``failed`` with the right failure mode and
leave its episode in the map.

- grasp loss (the pads lose their friction once the drawer is 5 cm open): the handle slips
  out, the learning skill sees the gripper close (``slipped_during_motion``);
- joint fault (the elbow's brake engages and its driver reports an error at 5 cm): the
  task supervision sees the report (``RobotFault``) and stops without moving the arm.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from robot_iface._cli_demo import object_iri
from robot_iface.service import FAULT_FAILURE_MODE
from robot_iface.sim import FaultInjector, GraspLoss, JointFault
from tests.robot_iface.service.served_sim import ServedSim

pytestmark = [pytest.mark.net, pytest.mark.sim, pytest.mark.slow]

SIM_OBJECT = "kitchen1/drawer_top_left"
OBJECT = object_iri(SIM_OBJECT)


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServedSim]:
    s = ServedSim(tmp_path_factory.mktemp("faults"))
    try:
        yield s
    finally:
        s.close()


def _explore_with(
    served: ServedSim, fault: Any, seen: dict[str, Any]
) -> tuple[dict[str, Any], FaultInjector]:
    """Explore the drawer with ``fault`` armed; ``seen`` gets the robot's joints and base
    in the physics step after the fault struck."""
    inj: FaultInjector = served.in_robot(
        lambda raw: FaultInjector(raw, fault, opened=(SIM_OBJECT, 0.05))
    )

    def note(raw: Any) -> None:
        if inj.fired and "q" not in seen:
            seen["q"] = raw.arm_state().positions.copy()
            seen["base"] = raw.base_pose().as_array()

    served.in_robot(lambda raw: raw.add_step_hook(note))
    try:
        acc = served.client.task(served.robot_id, {"action": "explore", "object": OBJECT})
        assert acc["status"] == "accepted", acc
        final = served.client.wait(served.robot_id, acc["task"], timeout_s=600)
        return final, inj
    finally:
        served.in_robot(lambda raw: raw.remove_step_hook(note))
        served.in_robot(lambda _raw: inj.clear())


def _robot_now(served: ServedSim) -> dict[str, Any]:
    def state(raw: Any) -> dict[str, Any]:
        return {
            "base": raw.base_pose().as_array(),
            "q": raw.arm_state().positions.copy(),
            "dq": float(np.max(np.abs(raw.arm_state().velocities))),
            "width": raw.gripper_width(),
            "force": float(np.linalg.norm(raw.wrist_wrench().force)),
            "opening": raw.world.opening(SIM_OBJECT),  # evaluation only
        }

    out: dict[str, Any] = served.in_robot(state)
    return out


def _episode(served: ServedSim, final: dict[str, Any]) -> Any:
    assert final.get("episode"), final
    episodes = {e.iri: e for e in served.map.episodes(OBJECT)}
    return episodes[final["episode"]]


def _reset_drawer(served: ServedSim) -> None:
    def close(raw: Any) -> None:
        raw.world.set_opening(SIM_OBJECT, 0.0)  # test set-up between two runs
        raw.step(0.2)

    served.in_robot(close)


def test_grasp_loss_mid_pull_fails_slipped_during_motion_safely(served: ServedSim) -> None:
    seen: dict[str, Any] = {}
    final, inj = _explore_with(served, GraspLoss(), seen)
    print(final)
    assert inj.fired, "the drawer never opened 5 cm: the fault was never injected"
    assert final["status"] == "failed", final
    assert final["failure_mode"] == "slipped_during_motion", final
    ep = _episode(served, final)
    assert ep.outcome == "failed" and ep.failure_mode == "slipped_during_motion"
    assert ep.action == "explore" and ep.robot == served.robot_id
    after = _robot_now(served)
    # the skills' safe state: gripper open, no contact, arm still
    assert after["width"] > 0.07 and after["force"] < 1.0 and after["dq"] < 0.2, after
    assert after["opening"] >= 0.05  # it failed in the middle, after the drawer moved
    assert np.allclose(after["base"][:2], seen["base"][:2], atol=0.03)  # the base stayed
    assert served.map.validate() == []
    _reset_drawer(served)


def test_joint_fault_mid_pull_fails_with_the_fault_and_the_arm_is_not_moved(
    served: ServedSim,
) -> None:
    seen: dict[str, Any] = {}
    final, inj = _explore_with(served, JointFault(joint="panda_joint4"), seen)
    print(final)
    assert inj.fired and "q" in seen, "the drawer never opened 5 cm"
    assert final["status"] == "failed", final
    assert final["failure_mode"] == FAULT_FAILURE_MODE, final
    assert "robot fault" in final["message"] and "panda_joint4" in final["message"], final
    ep = _episode(served, final)
    assert ep.outcome == "failed" and ep.failure_mode == FAULT_FAILURE_MODE
    assert ep.note is not None and "panda_joint4: joint stopped following" in ep.note
    assert "safe stop: base and torso held, gripper opened" in ep.note, ep.note
    after = _robot_now(served)
    # the faulted arm was not driven on: the elbow where the fault held it, the rest near
    # where it stopped; gripper open, handle released, base where it was
    assert abs(after["q"][3] - seen["q"][3]) < 2e-3, (after["q"], seen["q"])
    assert np.max(np.abs(after["q"] - seen["q"])) < 0.3, after["q"] - seen["q"]
    assert after["width"] > 0.07 and after["force"] < 1.0 and after["dq"] < 0.2, after
    assert np.allclose(after["base"][:2], seen["base"][:2], atol=0.03)
    assert served.map.validate() == []
    # cleared, the robot works again: the next task runs (and is not refused by the fault)
    _reset_drawer(served)
