"""The opened part in the collision world: a held part's box moves with the hand (along the
learned model once known) and stays where the hand lets go; the world's box queries."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import Pose, PrismaticModel, RevoluteModel
from articulation.errors import InvalidInputError
from robot_iface.skills import Box, CollisionWorld, HeldPart, Motion
from robot_iface.skills._geometry import PART_SUFFIX
from tests.robot_iface.fakes import KinematicRobot


def _drawer_world() -> CollisionWorld:
    body = Box(Pose((1.0, 0.0, 0.8)), (0.25, 0.3, 0.1), name="drawer")
    part = Box(Pose((1.0, 0.0, 0.8)), (0.25, 0.3, 0.1), name="drawer" + PART_SUFFIX)
    return CollisionWorld([body, part])


def test_vectorised_box_distances_agree_with_each_box() -> None:
    rng = np.random.default_rng(0)
    boxes = [
        Box(
            Pose.from_xyz_rpy(rng.uniform(-1, 1, 3), rng.uniform(-3, 3, 3)),
            rng.uniform(0.05, 0.4, 3),
        )
        for _ in range(6)
    ]
    world = CollisionWorld(boxes)
    pts = rng.uniform(-1.5, 1.5, (50, 3))
    d = world.box_distances(pts)
    for j, b in enumerate(boxes):
        assert np.allclose(d[:, j], b.distance(pts))


def test_move_box_is_seen_by_clearance_and_refuses_unknown_names() -> None:
    world = _drawer_world()
    probe = np.array([[1.45, 0.0, 0.8, 0.02]])  # 0.2 m in front of the closed drawer
    assert world.clearance(probe) == pytest.approx(0.18)
    world.move_box("drawer" + PART_SUFFIX, Pose((1.3, 0.0, 0.8)))  # pulled out 0.3 m
    assert world.clearance(probe) < 0.0
    with pytest.raises(InvalidInputError):
        world.move_box("nothing", Pose.identity())


def test_held_drawer_moves_along_its_model() -> None:
    model = PrismaticModel((1.3, 0.0, 0.8), (1.0, 0.0, 0.0), has_orientation=False)
    X_box = Pose((1.0, 0.0, 0.8))
    X_grip0 = model.forward(0.0)
    held = HeldPart("drawer#part", CollisionWorld(), X_box, X_grip0, model)
    # the hand 0.3 m out and a little off the line: the model decides
    X_now = Pose((1.6, 0.01, 0.81))
    assert np.allclose(held.pose_now(X_now).position, [1.3, 0.0, 0.8], atol=1e-9)


def test_held_door_leaf_turns_about_the_hinge() -> None:
    # hinge at the origin (vertical), grasp 0.5 m out along +x, leaf centred 0.25 m out
    model = RevoluteModel(
        (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), 0.5, (1.0, 0.0, 0.0), has_orientation=False
    )
    X_leaf = Pose((0.25, 0.0, 1.0))
    held = HeldPart("door#part", CollisionWorld(), X_leaf, model.forward(0.0), model)
    X = held.pose_now(model.forward(np.pi / 2))
    assert np.allclose(X.position, [0.0, 0.25, 1.0], atol=1e-9)
    assert np.allclose(X.rotation_matrix()[:, 0], [0.0, 1.0, 0.0], atol=1e-9)


def test_without_a_model_a_straight_pull_translates_the_part() -> None:
    X_box = Pose((1.0, 0.0, 0.8))
    X_g0 = Pose((1.3, 0.0, 0.8))
    held = HeldPart("drawer#part", CollisionWorld(), X_box, X_g0)
    X_now = Pose.from_xyz_rpy((1.5, 0.0, 0.8), (0.0, 0.0, 0.05))  # the wrist gave a little
    X = held.pose_now(X_now)
    assert np.allclose(X.position, [1.2, 0.0, 0.8])
    assert np.allclose(X.quaternion, [0.0, 0.0, 0.0, 1.0])


def test_motion_grasps_the_nearest_part_and_leaves_it_where_released() -> None:
    robot = KinematicRobot()
    hand = (robot.base_pose().as_pose() @ robot.forward_kinematics()).position
    world = CollisionWorld(
        [
            Box(Pose(np.add(hand, [0.3, 0.0, 0.0])), (0.25, 0.3, 0.1), name="drawer"),
            Box(Pose(np.add(hand, [0.3, 0.0, 0.0])), (0.25, 0.3, 0.1), name="drawer" + PART_SUFFIX),
            Box(Pose(np.add(hand, [0.3, 0.0, 0.5])), (0.25, 0.3, 0.1), name="upper" + PART_SUFFIX),
        ]
    )
    motion = Motion(robot, world=world, rng=np.random.default_rng(0))
    held = motion.grasped()
    assert held is not None and held.name == "drawer" + PART_SUFFIX
    # pretend the hand pulled 0.2 m back towards the robot before letting go
    held.X_world_gripper = held.X_world_gripper @ Pose((0.0, 0.0, 0.0))
    held.X_world_box = Pose(np.add(hand, [0.1, 0.0, 0.0]))
    motion.released()
    assert motion.held is None
    part = world.box("drawer" + PART_SUFFIX)
    assert part is not None and np.allclose(
        part.X_world_box.position, np.add(hand, [0.1, 0.0, 0.0])
    )
    # the static body and the other part did not move
    body = world.box("drawer")
    upper = world.box("upper" + PART_SUFFIX)
    assert body is not None and np.allclose(
        body.X_world_box.position, np.add(hand, [0.3, 0.0, 0.0])
    )
    assert upper is not None and np.allclose(
        upper.X_world_box.position, np.add(hand, [0.3, 0.0, 0.5])
    )


def test_no_part_within_reach_holds_nothing() -> None:
    robot = KinematicRobot()
    hand = (robot.base_pose().as_pose() @ robot.forward_kinematics()).position
    world = CollisionWorld(
        [Box(Pose(np.add(hand, [2.0, 0.0, 0.0])), (0.1, 0.1, 0.1), name="far#part")]
    )
    motion = Motion(robot, world=world, rng=np.random.default_rng(0))
    assert motion.grasped() is None
    motion.released()  # nothing held: nothing moves
    far = world.box("far#part")
    assert far is not None and np.allclose(far.X_world_box.position, np.add(hand, [2.0, 0.0, 0.0]))
