"""Cancelling a running task: the ``TaskRobot`` proxy stops it between control cycles and the
executor leaves the robot safe; served tasks record force and camera frames."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from knowledge import SemanticMap
from robot_iface.robot import BasePose
from robot_iface.service import LockedRobot, TaskCancelled, TaskQueue, TaskRequest, TaskRobot
from robot_iface.service._guard import BASE_SEGMENT_M
from robot_iface.service._sim import SimTaskExecutor
from robot_iface.viz import RerunRecorder
from tests.robot_iface.fakes import KinematicRobot


class Counting(KinematicRobot):
    def __init__(self) -> None:
        super().__init__()
        self.base_calls: list[BasePose] = []
        self.captures = 0

    def move_base(self, target: BasePose, *, timeout_s: float = 30.0) -> bool:
        self.base_calls.append(target)
        return super().move_base(target, timeout_s=timeout_s)

    def capture(self, *, low_res: bool = False):  # type: ignore[no-untyped-def]
        self.captures += 1
        return super().capture(low_res=low_res)


def test_the_next_robot_call_after_a_cancel_raises() -> None:
    stop = threading.Event()
    robot = TaskRobot(Counting(), should_stop=stop.is_set)
    for _ in range(5):
        robot.step(0.01)
    assert robot.arm_state().positions.shape == (6,)
    stop.set()
    with pytest.raises(TaskCancelled) as err:
        robot.step(0.01)
    assert err.value.cycle == 5 and robot.cycles == 5 and robot.cancelled is err.value
    # reads stop a cancelled task too: planning between motions reads the robot
    for read in (robot.arm_state, robot.base_pose, robot.forward_kinematics, robot.wrist_wrench):
        with pytest.raises(TaskCancelled):
            read()
    assert robot.now() >= 0.0 and robot.robot_id  # the clock and the identity stay readable
    for call in (
        lambda: robot.command_arm(np.zeros(6), stiffness=np.ones(6), damping=np.ones(6)),
        lambda: robot.move_base(BasePose(1.0, 0.0, 0.0)),
        lambda: robot.close_gripper(force_n=10.0),
        robot.open_gripper,
        lambda: robot.set_torso_height(0.1),
        lambda: robot.point_head(np.zeros(3)),
    ):
        with pytest.raises(TaskCancelled):
            call()
    # TaskCancelled is no Exception: the skills' broad handlers cannot swallow it
    assert not issubclass(TaskCancelled, Exception)


def test_base_drives_are_split_so_a_cancel_stops_between_segments() -> None:
    inner = Counting()
    calls = 0

    def stop() -> bool:
        return calls >= 2

    robot = TaskRobot(inner, should_stop=stop)
    assert robot.move_base(BasePose(0.3, 0.0, 0.0))
    assert len(inner.base_calls) == 2  # 0.3 m in segments of at most BASE_SEGMENT_M
    assert all(b.x <= 0.3 + 1e-9 for b in inner.base_calls) and BASE_SEGMENT_M < 0.3
    calls = 2
    with pytest.raises(TaskCancelled):
        robot.move_base(BasePose(2.0, 0.0, 0.0))
    inner.base_calls.clear()
    calls = 0

    def stop_after_one() -> bool:
        return len(inner.base_calls) >= 1

    robot = TaskRobot(inner, should_stop=stop_after_one)
    with pytest.raises(TaskCancelled):
        robot.move_base(BasePose(2.0, 0.0, 0.0))
    assert len(inner.base_calls) == 1  # stopped after the first 0.25 m segment


def test_force_and_camera_are_recorded_at_bounded_rates(tmp_path: Path) -> None:
    inner = Counting()
    rrd = tmp_path / "task.rrd"
    with RerunRecorder("test-task", rrd=rrd) as rec:
        robot = TaskRobot(inner, recorder=rec, force_hz=1000.0, camera_hz=1000.0)
        # 200 cycles of 10 ms = 2 s robot time; wall time bounds the rate too
        t0 = time.monotonic()
        for _ in range(200):
            robot.step(0.01)
        wall = time.monotonic() - t0
    assert robot.forces_logged >= 1 and robot.frames_logged >= 1
    assert robot.forces_logged <= 200 and robot.frames_logged <= min(200, int(wall * 1000) + 1)
    ents = {str(c.entity_path) for c in RrdReader(rrd).store().stream().to_chunks()}
    assert {
        "/plots/force",
        "/robot/camera",
        "/robot/camera/rgb",
        "/robot/camera/depth",
        "/robot/cloud",
    } <= ents

    slow = TaskRobot(Counting(), recorder=CountingRecorder(), force_hz=10.0, camera_hz=0.5)
    for _ in range(300):  # 3 s robot time
        slow.step(0.01)
    assert 1 <= slow.forces_logged <= 31
    assert 1 <= slow.frames_logged <= 2


class CountingRecorder:
    enabled = True

    def __init__(self) -> None:
        self.forces: list[float] = []

    def set_time(self, seconds: float) -> None:
        pass

    def log_force(self, force_n: float) -> None:
        self.forces.append(force_n)

    def log_camera(self, frame: object) -> None:
        pass

    def log_cloud(self, points: object) -> None:
        pass


# the simulated robot ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def kitchen(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[SemanticMap, LockedRobot]]:
    from robot_iface._cli_demo import write_prior_map
    from robot_iface.sim import SimConfig, SimRobot

    raw = SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny", robot_id="r1"))
    smap = SemanticMap.open("memory:")
    smap.init()
    write_prior_map(smap, raw)
    try:
        yield smap, LockedRobot(raw)
    finally:
        smap.close()
        raw.close()


@pytest.mark.sim
def test_cancel_mid_pull_stops_within_cycles_and_leaves_the_robot_safe(
    kitchen: tuple[SemanticMap, LockedRobot], tmp_path_factory: pytest.TempPathFactory
) -> None:
    from robot_iface._cli_demo import object_iri
    from robot_iface.tasks import TaskConfig

    smap, robot = kitchen
    obj = object_iri("kitchen1/drawer_top_left")
    cfg = TaskConfig(cache_dir=tmp_path_factory.mktemp("reach"))
    executor = SimTaskExecutor(smap, robot, task_config=cfg)
    statuses: list[str] = []
    queue = TaskQueue("r1", executor, publish=lambda s: statuses.append(s.status))
    try:
        task = queue.submit(TaskRequest("explore", obj))
        # wait until the robot holds the handle and pulls: gripper closed, contact force
        deadline = time.monotonic() + 600
        grasped_for = 0
        while time.monotonic() < deadline and grasped_for < 3:
            time.sleep(0.2)
            assert not queue.status(task.task).final, queue.status(task.task).as_json()
            with robot.lock:
                holding = robot.gripper_width() < 0.07
                force = float(np.linalg.norm(robot.wrist_wrench().force))
            grasped_for = grasped_for + 1 if holding and force > 2.0 else 0
        assert grasped_for >= 3, "the robot never grasped the handle"
        with robot.lock:  # no control cycle runs while the lock is held
            tr = executor.task_robot
            assert tr is not None
            cycle_at_cancel = tr.cycles
            base_at_cancel = robot.base_pose().as_array()
            queue.cancel(task.task)
        final = queue.wait(task.task, 300)
    finally:
        queue.close()
    assert final.status == "cancelled", final.as_json()
    assert tr.cancelled is not None
    # the task's next motion command after the request raised: at most one control cycle
    assert tr.cancelled.cycle - cycle_at_cancel <= 1, (tr.cancelled.cycle, cycle_at_cancel)
    # safe: gripper open, no contact force, arm back at the start, still, base where it was
    assert robot.gripper_width() > 0.07
    assert float(np.linalg.norm(robot.wrist_wrench().force)) < 1.0
    assert np.max(np.abs(robot.arm_state().positions - tr.q_start)) < 0.15
    assert np.linalg.norm(robot.arm_state().velocities) < 0.2
    assert np.allclose(robot.base_pose().as_array()[:2], base_at_cancel[:2], atol=0.01)
    # the episode: outcome cancelled, where it stopped and that it stopped safely
    assert final.episode is not None and final.message and "cancelled on request" in final.message
    episodes = {e.iri: e for e in smap.episodes(obj)}
    ep = episodes[final.episode]
    assert ep.outcome == "cancelled" and ep.failure_mode is None and ep.action == "explore"
    assert ep.note is not None and "safe stop: gripper opened" in ep.note
    assert smap.validate() == []
