"""Open and close a known drawer and a known door from the map alone (seeded simulator).

The map holds what an exploration leaves there: the learned model (canonical, q = 0
closed), its configuration range and the handle pose as grasped. Here they are written
from the simulator's ground truth (test setup); the tasks see only the map and the
``Robot`` protocol. Success is measured by the ground truth (evaluation only). Each test
opens from the map, then closes from where the open left the part: the handle is then
where the model's ``forward(q)`` puts it, not at its stored (closed) pose.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from articulation import ArticulationModel, PrismaticModel, RevoluteModel
from knowledge import HandleRecord, ModelRecord, SemanticMap
from robot_iface import tasks
from robot_iface._cli_demo import object_iri, write_prior_map
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.skills import gripper_pose_for_handle
from robot_iface.tasks import TaskConfig, TaskResult, model_to_record
from tests.robot_iface.sim.helpers import stand_in_front

pytestmark = [pytest.mark.sim, pytest.mark.slow]


@dataclass(frozen=True)
class Case:
    name: str
    #: the stored range as a share of the true one (an exploration stops short of the end)
    range_share: float
    #: the open must reach the stored range less this (m or rad); the close this of 0
    open_tol: float
    closed_tol: float


DRAWER = Case("drawer_top_left", 0.92, 0.04, 0.02)
#: about 50 degrees: one base pose covers it (a longer opening re-places the base and
#: re-grasps the open leaf mid-way, the skills' part, docs/skills.md)
DOOR = Case("cabinet_door_middle", 0.5, 0.12, 0.08)


def _learned_model(gt) -> ArticulationModel:  # type: ignore[no-untyped-def]
    """The model an exploration learns (canonical), from the ground truth (test setup)."""
    X_grasp = gripper_pose_for_handle(gt.X_world_handle_closed)
    if gt.joint_type == "prismatic":
        return PrismaticModel(
            X_grasp.position, gt.axis_direction_world, X_grasp.quaternion, has_orientation=False
        )
    axis = np.asarray(gt.axis_direction_world, dtype=float)
    p = X_grasp.position - np.asarray(gt.axis_point_world, dtype=float)
    foot = np.asarray(gt.axis_point_world) + axis * float(p @ axis)
    radial = X_grasp.position - foot
    return RevoluteModel(foot, axis, float(np.linalg.norm(radial)), radial, has_orientation=False)


class Known:
    """kitchen1 whose map knows one object (model, range, handle as grasped)."""

    def __init__(self, case: Case) -> None:
        self.case = case
        self.sim_id = f"kitchen1/{case.name}"
        self.robot = SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny", seed=0))
        self.smap = SemanticMap.open("memory:")
        write_prior_map(self.smap, self.robot)
        self.iri = object_iri(self.sim_id)
        gt = self.truth()
        handle = self.smap.handle_of(self.iri)
        stroke = gt.limits[1] - gt.limits[0]
        self.model: ModelRecord = model_to_record(
            _learned_model(gt),
            f"{self.iri}/model/learned",
            self.iri,
            range=(0.0, case.range_share * stroke),
            source="learned",
        )
        self.smap.put(
            self.model,
            HandleRecord(
                handle.iri, self.iri, handle.kind, gt.X_world_handle_closed, handle.specular
            ),
            robot="test",
        )
        # the robot was left in front of it, as after exploring it
        stand_in_front(self.robot, self.sim_id, distance_m=1.0)

    def truth(self):  # type: ignore[no-untyped-def]
        return self.robot.world.ground_truth(self.sim_id)

    def close(self) -> None:
        self.smap.close()
        self.robot.close()


@pytest.fixture(scope="module")
def cfg(tmp_path_factory: pytest.TempPathFactory) -> TaskConfig:
    return TaskConfig(cache_dir=tmp_path_factory.mktemp("reach-cache"), seed=0)


@pytest.fixture(params=[DRAWER, DOOR], ids=lambda c: c.name)
def known(request: pytest.FixtureRequest) -> Iterator[Known]:
    k = Known(request.param)
    yield k
    k.close()


def _summary(result: TaskResult) -> list[tuple[str, str, str | None, float | None, str | None]]:
    return [
        (e.action, e.outcome, e.failure_mode, e.configuration_reached, e.note)
        for e in result.episodes
    ]


def _assert_no_learning(k: Known, result: TaskResult, action: str) -> None:
    """The episode is an open / close along the stored model: nothing learned or written."""
    assert result.from_memory and not result.relearned and not result.disagrees
    for e in result.episodes:
        assert e.action == action and e.model == k.model.iri, _summary(result)
        assert "no learning" in (e.note or "")
    assert [m.iri for m in k.smap.models_of(k.iri)] == [k.model.iri]
    assert "explore" not in {e.action for e in k.smap.episodes(k.iri)}


def _assert_safe(k: Known) -> None:
    assert k.robot.gripper_width() > 0.07  # gripper open
    assert np.linalg.norm(k.robot.arm_state().velocities) < 0.2  # arm still


def test_open_then_close_from_the_map_alone(known: Known, cfg: TaskConfig) -> None:
    k = known
    _lo, hi = k.model.range  # type: ignore[misc]
    opened = tasks.open(k.smap, k.robot, k.iri, config=cfg)
    assert opened.succeeded, _summary(opened)
    _assert_no_learning(k, opened, "open")
    assert k.truth().opening >= hi - k.case.open_tol, (k.truth().opening, _summary(opened))
    _assert_safe(k)

    # the part stands open where the open left it: its handle is far from the stored
    # (closed) handle pose; the close finds it along the model and closes it
    closed = tasks.close(k.smap, k.robot, k.iri, config=cfg)
    assert closed.succeeded, _summary(closed)
    _assert_no_learning(k, closed, "close")
    assert k.truth().opening <= k.case.closed_tol, (k.truth().opening, _summary(closed))
    assert closed.episode.configuration_reached is not None
    assert closed.episode.configuration_reached <= k.case.closed_tol
    _assert_safe(k)
    assert k.smap.validate() == []
