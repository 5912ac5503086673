"""The evaluation interface: ground truth, forced openings, the prior map; reach limits."""

from __future__ import annotations

import numpy as np
import pytest

from robot_iface.robot import BasePose
from robot_iface.sim import SimConfig, SimRobot, SimWorld, load_kitchen
from tests.robot_iface.sim.helpers import handle_grasp_pose

pytestmark = pytest.mark.sim


def test_ground_truth_follows_the_opening() -> None:
    with SimWorld(load_kitchen("kitchen1")) as world:
        drawer = world.ground_truth("kitchen1/drawer_top_left")
        assert drawer.joint_type == "prismatic" and drawer.opening == 0.0
        world.set_opening("kitchen1/drawer_top_left", 0.2)
        moved = (
            world.handle_pose("kitchen1/drawer_top_left").position - drawer.X_world_handle.position
        )
        assert np.allclose(moved, 0.2 * drawer.axis_direction_world, atol=1e-6)
        door = world.ground_truth("kitchen1/cabinet_door_middle")
        world.set_opening("kitchen1/cabinet_door_middle", np.pi / 2)
        X = world.handle_pose("kitchen1/cabinet_door_middle")
        r0 = door.X_world_handle.position - door.axis_point_world
        r1 = X.position - door.axis_point_world
        assert np.linalg.norm(r1) == pytest.approx(np.linalg.norm(r0), abs=1e-6)
        assert np.dot(r0, r1) == pytest.approx(r0[2] * r1[2], abs=1e-6)  # 90 degrees about z
        with pytest.raises(ValueError, match=r"must lie in \[0.0, 1.75\]"):
            world.set_opening("kitchen1/cabinet_door_middle", 2.0)


def test_prior_map_has_seeded_errors_of_a_few_centimetres() -> None:
    with SimWorld(load_kitchen("kitchen5"), seed=11) as world:
        prior = world.prior_map()
        again = world.prior_map()
        other = world.prior_map(seed=12)
        assert len(prior) == 11
        errors = []
        for a, b, c in zip(prior, again, other, strict=True):
            truth = world.ground_truth(a.object_id).X_world_handle_closed
            assert np.array_equal(a.X_world_handle.position, b.X_world_handle.position)
            assert not np.array_equal(a.X_world_handle.position, c.X_world_handle.position)
            errors.append(np.linalg.norm(a.X_world_handle.position - truth.position))
        assert 0.005 < float(np.mean(errors)) < 0.05
        assert max(errors) < 0.07


def _reachable_from_the_front(robot: SimRobot, object_id: str) -> bool:
    spec = robot.world.kitchen.object(object_id)
    X_obj = spec.X_world_object()
    normal, right = X_obj.rotation_matrix()[:, 0], X_obj.rotation_matrix()[:, 1]
    X_handle = robot.world.handle_pose(object_id)
    grasp = handle_grasp_pose(X_handle)
    yaw = float(np.arctan2(-normal[1], -normal[0]))
    robot.set_torso_height(
        0.45 if X_handle.position[2] > 1.2 else max(0.0, X_handle.position[2] - 0.45)
    )
    for distance in (0.6, 0.7, 0.8, 0.9):
        for side in (-0.2, 0.0, 0.2):
            xy = X_handle.position + normal * distance + right * side
            base = BasePose(float(xy[0]), float(xy[1]), yaw)
            if robot.inverse_kinematics(base.as_pose().inverse() @ grasp) is not None:
                return True
    return False


@pytest.mark.parametrize(
    ("kitchen", "objects"),
    [("kitchen1", ["upper_door_right"]), ("kitchen5", ["upper_door_left", "upper_door_right"])],
)
def test_upper_cabinets_are_out_of_reach_and_base_cabinets_are_not(
    kitchen: str, objects: list[str]
) -> None:
    with SimRobot(SimConfig(kitchen=kitchen, renderer="tiny")) as robot:
        for name in objects:
            assert not _reachable_from_the_front(robot, f"{kitchen}/{name}")
        assert _reachable_from_the_front(robot, robot.world.kitchen.objects[1].object_id)
