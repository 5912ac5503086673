"""A part reconstructed along a simulated re-open is stored with where its frame was, and
``render_map`` draws it on the drawer: where the re-open left the drawer, and at the front
once an episode left it closed.

The known model is written into the map as a previous exploration would have left it (from
the simulator's ground truth: test setup and evaluation only; the tasks see the map and the
``Robot`` protocol).
"""

from __future__ import annotations

from dataclasses import replace
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from articulation import PrismaticModel
from knowledge import HandleRecord, SemanticMap
from robot_iface import tasks
from robot_iface._cli_demo import object_iri, write_prior_map
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.skills import gripper_pose_for_handle
from robot_iface.tasks import TaskConfig, model_to_record
from robot_iface.viz import render_map
from tests.robot_iface.sim.helpers import stand_in_front

pytestmark = [pytest.mark.sim, pytest.mark.slow]

OBJ = "drawer_top_left"


def _drawn(rrd: Path) -> np.ndarray:
    """The part's points in the recording (world frame)."""
    rows = [
        np.array(v, dtype=float)
        for chunk in RrdReader(rrd).store().stream().to_chunks()
        if str(chunk.entity_path) == f"/map/kitchen1/{OBJ}/part"
        for v in chunk.to_record_batch().column("Points3D:positions").to_pylist()
        if v
    ]
    assert len(rows) == 1, f"{len(rows)} part rows"
    return rows[0]


def test_a_reconstructed_part_is_drawn_on_its_drawer(tmp_path: Path) -> None:
    robot = SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny"))
    smap = SemanticMap.open("memory:")
    try:
        write_prior_map(smap, robot)
        iri = object_iri(f"kitchen1/{OBJ}")
        gt = robot.world.ground_truth(f"kitchen1/{OBJ}")
        X_grasp = gripper_pose_for_handle(gt.X_world_handle_closed)
        model = PrismaticModel(
            X_grasp.position, gt.axis_direction_world, X_grasp.quaternion, has_orientation=False
        )
        stroke = gt.limits[1] - gt.limits[0]
        rec = model_to_record(
            model, f"{iri}/model/known", iri, range=(0.0, 0.9 * stroke), source="learned"
        )
        handle = smap.handle_of(iri)
        smap.put(
            rec,
            HandleRecord(handle.iri, iri, handle.kind, gt.X_world_handle_closed, handle.specular),
            robot="test",
        )
        stand_in_front(robot, f"kitchen1/{OBJ}", distance_m=1.0)
        cfg = TaskConfig(cache_dir=tmp_path / "cache", parts_dir=tmp_path / "parts")
        opened = tasks.open(smap, robot, iri, config=cfg)
        # (the part is what matters here, not whether the open reached its goal)
        assert opened.part is not None, opened.episode.note
        # the stored part says where its frame (the grasp frame) was, and at which opening
        [part] = smap.parts_of(iri)
        assert part.pose is not None and part.configuration is not None
        assert -0.02 <= part.configuration <= 0.9 * stroke + 0.02
        assert part.mesh_file is not None and Path(part.mesh_file.removeprefix("file://")).is_file()
        X_then = model.forward(part.configuration)
        assert np.linalg.norm(part.pose.position - X_then.position) < 0.03

        def along(points: np.ndarray) -> float:
            """Median depth of the drawn points along the opening direction, from the
            closed front (metres)."""
            return float(np.median((points - gt.axis_point_world) @ gt.axis_direction_world))

        def left_at(n: int, q: float) -> None:
            """An episode that left the drawer at ``q`` (after the open's)."""
            ep = opened.episode
            start = ep.end + timedelta(seconds=10 * n)
            smap.put(replace(ep, iri=f"{ep.iri}-{n}", start=start, end=start + timedelta(seconds=5),
                             outcome="succeeded", failure_mode=None, configuration_reached=q))  # fmt: skip

        # drawn where the drawer is now (the map told where the open left it) ...
        now = robot.world.ground_truth(f"kitchen1/{OBJ}").opening
        assert now > 0.1, now
        left_at(1, now)
        render_map(smap, tmp_path / "open.rrd")
        drawn = _drawn(tmp_path / "open.rrd")
        assert len(drawn) == part.point_count
        assert abs(along(drawn) - now) < 0.04, (along(drawn), now)
        # ... and at the front once an episode left it closed
        left_at(2, 0.0)
        render_map(smap, tmp_path / "closed.rrd")
        drawn = _drawn(tmp_path / "closed.rrd")
        assert abs(along(drawn)) < 0.04, along(drawn)
        # across the front: around the handle, within the drawer's width
        offsets = drawn - gt.X_world_handle_closed.position
        lateral = offsets - np.outer(offsets @ gt.axis_direction_world, gt.axis_direction_world)
        assert np.median(np.linalg.norm(lateral, axis=1)) < 0.25
        assert smap.validate() == []
    finally:
        smap.close()
        robot.close()
