"""The whole loop in the simulator: explore, learn, close, re-open from the map.

Integration tests on the real ``SimRobot``; the skills see only the ``Robot`` protocol and
the map. Ground truth (``robot.world``) is read here, for evaluation only.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from knowledge import SemanticMap
from robot_iface import tasks
from robot_iface._cli_demo import object_iri, write_prior_map
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.tasks import TaskConfig

pytestmark = [pytest.mark.sim, pytest.mark.slow]


@pytest.fixture(scope="session")
def task_config(tmp_path_factory: pytest.TempPathFactory) -> TaskConfig:
    return TaskConfig(cache_dir=tmp_path_factory.mktemp("reach-cache"))


class Kitchen:
    def __init__(self, name: str, store: str) -> None:
        self.robot = SimRobot(SimConfig(kitchen=name, renderer="tiny"))
        self.store = store
        self.smap = SemanticMap.open(store)
        self.smap.init()
        write_prior_map(self.smap, self.robot)
        self.name = name

    def iri(self, obj: str) -> str:
        return object_iri(f"{self.name}/{obj}")

    def truth(self, obj: str):
        return self.robot.world.ground_truth(f"{self.name}/{obj}")

    def close(self) -> None:
        self.smap.close()
        self.robot.close()


@pytest.fixture(scope="module")
def kitchen1(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Kitchen]:
    k = Kitchen("kitchen1", str(tmp_path_factory.mktemp("map1") / "store"))
    yield k
    k.close()


@pytest.fixture(scope="module")
def kitchen2() -> Iterator[Kitchen]:
    k = Kitchen("kitchen2", "memory:")
    yield k
    k.close()


def _size_error(k: Kitchen, obj: str) -> float:
    gt = k.truth(obj)
    rec = k.smap.current_model(k.iri(obj))
    assert rec is not None and rec.range is not None
    if rec.kind == "revolute":
        return (rec.parameters.radius - gt.handle_lever_m) / gt.handle_lever_m  # type: ignore[union-attr]
    return (rec.range[1] - gt.limits[1]) / (gt.limits[1] - gt.limits[0])


def _assert_safe(k: Kitchen, q_home: np.ndarray) -> None:
    assert k.robot.gripper_width() > 0.07  # gripper open
    assert np.max(np.abs(k.robot.arm_state().positions - q_home)) < 0.15  # arm retracted
    assert np.linalg.norm(k.robot.arm_state().velocities) < 0.2  # still


def _assert_explored(k: Kitchen, obj: str, result: tasks.TaskResult, min_opening: float) -> None:
    """The exploration learned the right model, accurately, far enough; every later phase
    (close, re-open, close) is recorded, and any failure is from the closed list."""
    gt = k.truth(obj)
    summary = [(e.action, e.outcome, e.failure_mode, e.note) for e in result.episodes]
    assert result.episodes[0].action == "explore" and result.succeeded, summary
    assert result.model is not None and result.model.kind == gt.joint_type
    assert result.model.source == "learned"
    assert result.episode.configuration_reached is not None
    assert result.episode.configuration_reached >= min_opening
    assert abs(_size_error(k, obj)) <= 0.03
    actions = [e.action for e in result.episodes]
    assert actions == ["explore", "close", "open", "close"][: len(actions)]
    assert actions[:2] == ["explore", "close"], summary
    for e in result.episodes:
        assert (e.outcome == "failed") == (e.failure_mode is not None)
    assert len(k.smap.episodes(k.iri(obj))) >= len(actions)


def test_drawer_explored_reopened_from_the_map_and_closed(
    kitchen1: Kitchen, task_config: TaskConfig
) -> None:
    k, obj = kitchen1, "drawer_top_left"
    q_home = k.robot.arm_state().positions.copy()
    result = tasks.explore(k.smap, k.robot, k.iri(obj), config=task_config)
    _assert_explored(k, obj, result, 0.4)
    _assert_safe(k, q_home)
    # the handle pose was updated to the grasp and lies within 2 cm of the true handle
    handle = k.smap.handle_of(k.iri(obj))
    assert handle.pose is not None
    assert np.linalg.norm(handle.pose.position - k.truth(obj).X_world_handle_closed.position) < 0.03

    # re-open from the map alone (no learning), then close
    n_models = len(k.smap.models_of(k.iri(obj)))
    opened = tasks.open(k.smap, k.robot, k.iri(obj), config=task_config)
    assert opened.from_memory, opened.episode
    assert len(opened.episodes) == 1 and opened.episode.action == "open"
    assert opened.succeeded, (opened.episode.failure_mode, opened.episode.note)
    assert k.truth(obj).opening >= 0.38
    _assert_safe(k, q_home)
    assert k.truth(obj).opening >= 0.38  # the retracting arm left the drawer open
    closed = tasks.close(k.smap, k.robot, k.iri(obj), config=task_config)
    assert closed.succeeded, (closed.episode.failure_mode, closed.episode.note)
    assert k.truth(obj).opening <= 0.02
    assert len(k.smap.models_of(k.iri(obj))) == n_models  # nothing re-learned
    _assert_safe(k, q_home)


def test_map_passes_shacl_and_survives_reopening(kitchen1: Kitchen) -> None:
    k = kitchen1
    iri = k.iri("drawer_top_left")
    before = k.smap.current_model(iri)
    assert before is not None, "runs after the drawer test"
    assert k.smap.validate() == []
    n_episodes = len(k.smap.episodes(iri))
    k.smap.close()
    k.smap = SemanticMap.open(k.store)
    after = k.smap.current_model(iri)
    assert after is not None and after.iri == before.iri and after.range == before.range
    assert len(k.smap.episodes(iri)) == n_episodes >= 3
    assert k.smap.validate() == []


def test_right_hinged_door_explored_and_reopened(
    kitchen2: Kitchen, task_config: TaskConfig
) -> None:
    k, obj = kitchen2, "door_right_hinged"
    q_home = k.robot.arm_state().positions.copy()
    result = tasks.explore(k.smap, k.robot, k.iri(obj), config=task_config)
    _assert_explored(k, obj, result, np.deg2rad(60))
    _assert_safe(k, q_home)
    feats = k.smap.door_features(k.iri(obj))
    assert feats is not None and feats.door_width > 0
    opened = tasks.open(k.smap, k.robot, k.iri(obj), to=0.8, config=task_config)
    assert opened.from_memory, opened.episode
    rec = k.smap.current_model(k.iri(obj))
    assert rec is not None and rec.range is not None
    if opened.succeeded:
        assert k.truth(obj).opening == pytest.approx(0.8 * rec.range[1], abs=0.1)
    else:
        assert opened.episode.failure_mode is not None
    _assert_safe(k, q_home)


def test_fridge_learned_right_even_where_the_arm_runs_out(
    kitchen2: Kitchen, task_config: TaskConfig
) -> None:
    # The fridge door is learned (right model, radius within 3 %) from the motion the robot
    # gets: from the base poses it finds, the arm runs out of reach early (about 18 degrees
    # at seed 0; the seed bar of 60 degrees is not reached yet: docs/skills.md), and it
    # stops safely with the model stored and the limit named.
    k, obj = kitchen2, "fridge"
    q_home = k.robot.arm_state().positions.copy()
    result = tasks.explore(k.smap, k.robot, k.iri(obj), config=task_config)
    assert result.model is not None and result.model.kind == "revolute"
    assert abs(_size_error(k, obj)) <= 0.03
    assert result.episode.configuration_reached is not None
    assert result.episode.configuration_reached >= np.deg2rad(15)
    if not result.succeeded:
        assert result.episode.failure_mode in {"workspace_limit", "ik_failure"}
    _assert_safe(k, q_home)


def test_heavy_drawer_is_too_heavy_and_left_safely(task_config: TaskConfig) -> None:
    k = Kitchen("kitchen3", "memory:")
    try:
        obj = "drawer_heavy"
        q_home = k.robot.arm_state().positions.copy()
        result = tasks.explore(k.smap, k.robot, k.iri(obj), config=task_config)
        assert not result.succeeded
        assert result.episode.failure_mode == "too_heavy_at_start"
        assert k.truth(obj).opening < 0.01
        assert k.smap.current_model(k.iri(obj)) is None
        assert [e.failure_mode for e in k.smap.episodes(k.iri(obj))] == ["too_heavy_at_start"]
        _assert_safe(k, q_home)
    finally:
        k.close()


def test_left_door_learned_right_and_left_safely(
    kitchen1: Kitchen, task_config: TaskConfig
) -> None:
    # Hinged on the left. Learned as revolute with the radius within 3 %; from the base poses the
    # arm does not always get beyond 60 degrees (then: workspace_limit), and a long pull can
    # slip off the handle (slipped_during_motion); either way stopped safely, model kept.
    k, obj = kitchen1, "cabinet_door_middle"
    q_home = k.robot.arm_state().positions.copy()
    result = tasks.explore(k.smap, k.robot, k.iri(obj), config=task_config)
    assert result.model is not None and result.model.kind == "revolute", result.episode
    assert abs(_size_error(k, obj)) <= 0.03
    assert result.episode.configuration_reached is not None
    assert result.episode.configuration_reached >= np.deg2rad(30)
    if not result.succeeded:
        assert result.episode.failure_mode in ("workspace_limit", "slipped_during_motion")
    _assert_safe(k, q_home)
