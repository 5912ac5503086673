"""Re-open and close a known object from the map alone, without learning; fall back to the
learning controller only when execution disagrees with the stored model (keeping history);
reconstruct the moving part along a re-open and store it with the episode.

The known model is written into the map here as a previous exploration would have left it
(built from the simulator's ground truth: test setup and evaluation only; the tasks see
the map and the ``Robot`` protocol).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from articulation import PrismaticModel
from knowledge import HandleRecord, SemanticMap
from robot_iface import tasks
from robot_iface._cli_demo import object_iri, write_prior_map
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.skills import gripper_pose_for_handle
from robot_iface.tasks import TaskConfig, model_to_record
from tests.robot_iface.sim.helpers import stand_in_front

pytestmark = [pytest.mark.sim, pytest.mark.slow]

OBJ = "drawer_top_left"


class Known:
    """kitchen1 with ``OBJ`` known to the map (a model and the grasped handle pose)."""

    def __init__(self, *, yaw_error_deg: float = 0.0, range_scale: float = 0.9) -> None:
        self.robot = SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny"))
        self.smap = SemanticMap.open("memory:")
        write_prior_map(self.smap, self.robot)
        self.iri = object_iri(f"kitchen1/{OBJ}")
        gt = self.truth()
        handle = self.smap.handle_of(self.iri)
        X_handle = gt.X_world_handle_closed
        X_grasp = gripper_pose_for_handle(X_handle)
        direction = Rotation.from_euler("z", np.radians(yaw_error_deg)).apply(
            gt.axis_direction_world
        )
        model = PrismaticModel(
            X_grasp.position, direction, X_grasp.quaternion, has_orientation=False
        )
        stroke = gt.limits[1] - gt.limits[0]
        self.model = model_to_record(
            model,
            f"{self.iri}/model/known",
            self.iri,
            range=(0.0, range_scale * stroke),
            source="learned",
        )
        self.smap.put(
            self.model,
            HandleRecord(handle.iri, self.iri, handle.kind, X_handle, handle.specular),
            robot="test",
        )
        # the robot was left in front of the drawer (as after exploring it)
        stand_in_front(self.robot, f"kitchen1/{OBJ}", distance_m=1.0)

    def truth(self):
        return self.robot.world.ground_truth(f"kitchen1/{OBJ}")

    def close(self) -> None:
        self.smap.close()
        self.robot.close()


@pytest.fixture(scope="module")
def cfg(tmp_path_factory: pytest.TempPathFactory) -> TaskConfig:
    return TaskConfig(cache_dir=tmp_path_factory.mktemp("reach-cache"))


@pytest.fixture(scope="module")
def known() -> Iterator[Known]:
    k = Known()
    yield k
    k.close()


def _assert_safe(k: Known, q_home: np.ndarray) -> None:
    assert k.robot.gripper_width() > 0.07
    assert np.max(np.abs(k.robot.arm_state().positions - q_home)) < 0.15
    assert np.linalg.norm(k.robot.arm_state().velocities) < 0.2


def test_reopen_and_close_from_the_map_without_learning(
    known: Known, cfg: TaskConfig, tmp_path: Path
) -> None:
    k = known
    q_home = k.robot.arm_state().positions.copy()
    with_parts = TaskConfig(cache_dir=cfg.cache_dir, parts_dir=tmp_path / "parts")
    opened = tasks.open(k.smap, k.robot, k.iri, config=with_parts)
    summary = (opened.episode.outcome, opened.episode.failure_mode, opened.episode.note)
    assert opened.succeeded, summary
    assert opened.from_memory and not opened.relearned and not opened.disagrees
    # the episode shows it: an open along the stored model, no learning, no new model
    assert opened.episode.action == "open" and opened.episode.model == k.model.iri
    assert "no learning" in (opened.episode.note or "")
    assert [m.iri for m in k.smap.models_of(k.iri)] == [k.model.iri]
    assert k.smap.current_model(k.iri).iri == k.model.iri  # type: ignore[union-attr]
    # it opened (to the stored range, short of the end by the margin)
    _lo, hi = k.model.range  # type: ignore[misc]
    assert k.truth().opening >= hi - 0.04
    _assert_safe(k, q_home)
    # the moving part was reconstructed along the way and stored with the episode
    assert opened.part is not None, opened.episode.note
    assert opened.part.point_count >= 30
    assert [p.iri for p in k.smap.parts_of(k.iri)] == [opened.part.iri]
    assert Path(opened.part.file.removeprefix("file://")).is_file()

    closed = tasks.close(k.smap, k.robot, k.iri, config=cfg)
    assert closed.succeeded, (closed.episode.failure_mode, closed.episode.note)
    assert closed.from_memory and closed.episode.action == "close"
    assert k.truth().opening <= 0.02  # closed
    assert [m.iri for m in k.smap.models_of(k.iri)] == [k.model.iri]
    _assert_safe(k, q_home)
    assert k.smap.validate() == []


def test_a_model_that_disagrees_falls_back_to_learning_and_keeps_history(
    cfg: TaskConfig,
) -> None:
    k = Known(yaw_error_deg=40.0)  # the stored drawer pulls 40 degrees off its true axis
    try:
        result = tasks.open(k.smap, k.robot, k.iri, config=cfg)
        summary = [(e.action, e.outcome, e.failure_mode, e.note) for e in result.episodes]
        assert result.disagrees and result.relearned and not result.from_memory, summary
        first = result.episodes[0]
        assert first.action == "open" and first.outcome == "failed", summary
        assert first.failure_mode in ("blocked", "too_heavy_at_start", "too_heavy_during_motion")
        assert "explore" in [e.action for e in result.episodes], summary
        # learned again: the new model is current and right, the old one stays as history
        models = k.smap.models_of(k.iri)
        assert len(models) == 2 and k.model.iri in {m.iri for m in models}
        current = k.smap.current_model(k.iri)
        assert current is not None and current.iri != k.model.iri
        assert current.kind == "prismatic" and current.source == "learned"
        d = np.asarray(current.parameters.direction)  # type: ignore[union-attr]
        assert float(d @ k.truth().axis_direction_world) > np.cos(np.radians(5.0))
        assert k.smap.validate() == []
    finally:
        k.close()


def test_reopen_into_the_end_stop_ends_there_not_in_a_timeout(cfg: TaskConfig) -> None:
    # the stored range runs 6 % past the true end stop: the goal lies beyond it
    k = Known(range_scale=1.06)
    try:
        stroke = k.truth().limits[1] - k.truth().limits[0]
        opened = tasks.open(k.smap, k.robot, k.iri, config=cfg)
        note = opened.episode.note or ""
        assert opened.succeeded, (opened.episode.failure_mode, note)
        assert "end stop" in note or "reached" in note, note
        assert k.truth().opening >= stroke - 0.02
        assert not opened.relearned
    finally:
        k.close()


def test_a_part_moved_since_it_was_left_is_found_before_the_grasp(
    cfg: TaskConfig, tmp_path: Path
) -> None:
    k = Known()
    try:
        with_parts = TaskConfig(cache_dir=cfg.cache_dir, parts_dir=tmp_path / "parts")
        opened = tasks.open(k.smap, k.robot, k.iri, config=with_parts)
        assert opened.succeeded and opened.part is not None, opened.episode.note
        # someone pushes the drawer nearly shut: the map still says open, and the handle
        # lies beyond the grasp's search along the model
        k.robot.world.set_opening(f"kitchen1/{OBJ}", 0.03)
        closed = tasks.close(k.smap, k.robot, k.iri, config=cfg)
        summary = [(e.outcome, e.failure_mode, e.note) for e in closed.episodes]
        assert closed.succeeded, summary
        assert k.truth().opening <= 0.02
        # a part left open is looked for with the camera before the grasp (the front moved
        # along the model): it is seen nearly shut and closed from there at the first attempt
        assert [e.failure_mode for e in closed.episodes] == [None], summary
    finally:
        k.close()


def test_a_part_seen_at_the_goal_is_done_at_once_without_motion(cfg: TaskConfig) -> None:
    k = Known()
    try:
        lo, hi = k.model.range  # type: ignore[misc]
        base0 = k.robot.base_pose()
        q_home = k.robot.arm_state().positions.copy()
        n_episodes = len(k.smap.episodes(k.iri))
        # the caller sees the drawer closed (within the closing tolerance): closing it is done
        closed = tasks.close(k.smap, k.robot, k.iri, config=cfg, q_from=lo + 0.01)
        summary = [(e.outcome, e.failure_mode, e.note) for e in closed.episodes]
        assert closed.succeeded and len(closed.episodes) == 1, summary
        assert closed.from_memory and closed.episode.action == "close"
        # no motion: the arm, the base and the drawer stayed where they were
        b = k.robot.base_pose()
        assert abs(b.x - base0.x) + abs(b.y - base0.y) < 0.01 and abs(b.yaw - base0.yaw) < 0.01
        assert np.max(np.abs(k.robot.arm_state().positions - q_home)) < 0.02
        assert "already closed" in (closed.episode.note or ""), summary
        assert closed.episode.configuration_reached == pytest.approx(lo + 0.01)
        assert k.truth().opening <= 0.02
        # the episode is in the map, and the map now says it was left closed
        assert len(k.smap.episodes(k.iri)) == n_episodes + 1
        assert tasks.left_open(k.smap, k.iri, config=cfg) is None
        # seen fully open: opening it all the way is done at once too
        opened = tasks.open(k.smap, k.robot, k.iri, config=cfg, q_from=hi)
        summary = [(e.outcome, e.failure_mode, e.note) for e in opened.episodes]
        assert opened.succeeded and len(opened.episodes) == 1, summary
        assert "already open" in (opened.episode.note or ""), summary
        assert np.max(np.abs(k.robot.arm_state().positions - q_home)) < 0.02
        assert k.truth().opening <= 0.02  # nothing moved it (the map is told, not the world)
        # the map now says it was left open
        assert tasks.left_open(k.smap, k.iri, config=cfg) is not None
        assert k.smap.validate() == []
    finally:
        k.close()
