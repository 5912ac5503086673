"""A served task's robot (``TaskRobot``) records force and camera on the time line, at
bounded rates; read back with rerun's own reader."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader

from articulation import Pose
from robot_iface.robot import CameraIntrinsics, RGBDFrame, Wrench
from robot_iface.service import TaskRobot
from robot_iface.viz import RerunRecorder
from tests.robot_iface.fakes import KinematicRobot


class Pulling(KinematicRobot):
    """A robot double that pulls with a force growing over time and sees a wall."""

    def wrist_wrench(self) -> Wrench:
        return Wrench(np.array([0.0, 0.0, -10.0 * self.now()]), np.zeros(3))

    def capture(self, *, low_res: bool = False) -> RGBDFrame:
        k = CameraIntrinsics(fx=50.0, fy=50.0, cx=16.0, cy=12.0, width=32, height=24)
        return RGBDFrame(
            np.full((24, 32, 3), 128, np.uint8),
            np.full((24, 32), 1.5, np.float32),
            k,
            Pose(np.array([0.0, 0.0, 1.4]), np.array([0.0, 0.0, 0.0, 1.0])),
            stamp_s=self.now(),
        )


def _rows(rrd: Path, path: str) -> int:
    return sum(
        c.num_rows
        for c in RrdReader(rrd).store().stream().to_chunks()
        if str(c.entity_path) == path
    )


def test_task_robot_records_force_and_camera_on_the_time_line(tmp_path: Path) -> None:
    rrd = tmp_path / "task.rrd"
    with RerunRecorder("test", rrd=rrd) as rec:
        robot = TaskRobot(Pulling(), recorder=rec, force_hz=10.0, camera_hz=1.0)
        t0 = time.monotonic()
        for _ in range(300):  # 3 s of robot time in 10 ms cycles, at least 1.5 s of wall time
            robot.step(0.01)
            time.sleep(0.005)
        wall = time.monotonic() - t0
    chunks = list(RrdReader(rrd).store().stream().to_chunks())
    timelines = {str(c.entity_path): set(c.timeline_names) for c in chunks}
    for path in ("/plots/force", "/robot/camera/rgb", "/robot/camera/depth", "/robot/cloud"):
        assert path in timelines, sorted(timelines)
        assert "sim_time" in timelines[path]
    # rates bounded by robot time (3 s) and wall time: at most 10 Hz force, 1 Hz camera
    forces, frames = _rows(rrd, "/plots/force"), _rows(rrd, "/robot/camera/rgb")
    assert forces == robot.forces_logged and frames == robot.frames_logged
    assert 5 <= forces <= min(31, int(wall * 10) + 1), (forces, wall)
    assert 1 <= frames <= min(4, int(wall) + 1), (frames, wall)
