"""Whole-arm collision model: every link of the arm, not only the hand, against the perceived
world and the robot's own body; planned motions keep the elbow out of obstacles.

On the real ``SimRobot`` (its kinematics through the ``Robot`` protocol); the simulator's
link poses are read here only to check the model (evaluation).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest

from articulation import Pose
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.skills import (
    ArmGeometry,
    Box,
    CollisionWorld,
    GripperGeometry,
    Motion,
    arm_state_checker,
    default_geometry,
    plan_joint_path,
)
from robot_iface.skills._geometry import panda_frames
from tests.robot_iface.fakes import KinematicRobot

pytestmark = [pytest.mark.sim]

#: The arm turned to either side (joint 1), the elbow up and out; half-way between them
#: the elbow passes 0.26 m in front of the shoulder, the hand 0.4 m further out and lower.
Q_A = np.array([-1.4, 0.6, 0.0, -2.2, 0.0, 2.4, 0.78])
Q_B = np.array([1.4, 0.6, 0.0, -2.2, 0.0, 2.4, 0.78])


@pytest.fixture(scope="module")
def robot() -> Iterator[SimRobot]:
    r = SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny"))
    yield r
    r.close()


def _world_spheres(robot: SimRobot, geom: ArmGeometry, q: np.ndarray) -> np.ndarray:
    s = np.array(geom.spheres_base(q))
    s[:, :3] = robot.base_pose().as_pose().transform_points(s[:, :3])
    return s


def _elbow(robot: SimRobot, geom: ArmGeometry, q: np.ndarray) -> np.ndarray:
    s = _world_spheres(robot, geom, q)
    return s[geom.link_of_sphere() == 2][0, :3]  # link 4: the elbow


def _dense(path: np.ndarray, res: float = 0.01) -> Iterator[np.ndarray]:
    for a, b in itertools.pairwise(path):
        n = int(np.ceil(np.max(np.abs(b - a)) / res)) + 1
        for t in np.linspace(0, 1, n):
            yield a + (b - a) * t


def test_arm_kinematics_match_the_robot(robot: SimRobot) -> None:
    geom = ArmGeometry.for_robot(robot)
    assert geom is not None
    rng = np.random.default_rng(3)
    lo, hi = robot.arm_joint_limits()
    for _ in range(5):
        q = rng.uniform(lo, hi)
        tcp = geom.frames_base(q)[10]
        assert np.allclose(tcp, robot.forward_kinematics(q).matrix(), atol=1e-4)
    # the link frames are where the simulator has them (ground truth, evaluation only)
    q = robot.arm_state().positions
    frames = geom.frames_base(q)
    X_bw = robot.base_pose().as_pose().inverse()
    for frame, link in (
        (1, "panda_link1"),
        (4, "panda_link4"),
        (5, "panda_link5"),
        (7, "panda_link7"),
    ):
        st = p.getLinkState(robot.body, robot._links[link], physicsClientId=robot.world.client)
        assert np.allclose(frames[frame, :3, 3], X_bw.transform_points([st[4]])[0], atol=1e-3)


def test_an_arm_it_does_not_know_falls_back_to_the_hand() -> None:
    fake = KinematicRobot()  # six joints, not a Panda
    assert ArmGeometry.for_robot(fake) is None
    assert isinstance(default_geometry(fake), GripperGeometry)


def test_elbow_in_a_box_is_a_collision_the_hand_model_misses(robot: SimRobot) -> None:
    geom = ArmGeometry.for_robot(robot)
    assert geom is not None
    elbow = _elbow(robot, geom, Q_A)
    world = CollisionWorld([Box(Pose(elbow), np.full(3, 0.04), name="shelf_edge")])
    X_wb = robot.base_pose().as_pose()
    hand = GripperGeometry(robot)
    hand_only = arm_state_checker(hand, world, X_wb)
    whole_arm = arm_state_checker(geom, world, X_wb)
    assert hand_only(Q_A)  # the old model: the hand is far from the box
    assert not whole_arm(Q_A)
    assert not world.in_collision(_world_spheres(robot, geom, Q_B))


def test_planned_path_keeps_the_elbow_out_of_a_box(robot: SimRobot) -> None:
    geom = ArmGeometry.for_robot(robot)
    assert geom is not None
    # the box sits where the elbow passes half-way along the straight joint-space line
    elbow = _elbow(robot, geom, (Q_A + Q_B) / 2)
    box = Box(Pose(elbow), np.full(3, 0.05), name="cabinet_corner")
    world = CollisionWorld([box])
    X_wb = robot.base_pose().as_pose()
    lo, hi = robot.arm_joint_limits()
    hand_free = arm_state_checker(GripperGeometry(robot), world, X_wb)
    arm_free = arm_state_checker(geom, world, X_wb, self_margin_m=-np.inf)
    old = plan_joint_path(
        Q_A, Q_B, free=hand_free, lower=lo, upper=hi, rng=np.random.default_rng(0)
    )
    assert old is not None and len(old) == 2  # the hand-only plan: straight through
    assert not all(arm_free(q) for q in _dense(old))
    path = plan_joint_path(
        Q_A, Q_B, free=arm_free, lower=lo, upper=hi, rng=np.random.default_rng(0)
    )
    assert path is not None
    assert np.allclose(path[0], Q_A) and np.allclose(path[-1], Q_B)
    assert all(arm_free(q) for q in _dense(path))


def test_motion_plans_with_the_whole_arm_by_default(robot: SimRobot) -> None:
    motion = Motion(robot, rng=np.random.default_rng(1))
    assert isinstance(motion.geometry, ArmGeometry)
    geom = motion.geometry
    elbow = _elbow(robot, geom, (Q_A + Q_B) / 2)
    world = CollisionWorld([Box(Pose(elbow), np.full(3, 0.05), name="corner")])
    motion.world = world
    robot_q = robot.arm_state().positions
    path = motion.plan(Q_A)
    assert path is not None and np.allclose(path[0], robot_q)
    kitchen, _ = motion.clearances(Q_A)
    assert kitchen > 0.01
    # an elbow-blocked straight line is planned around
    free = motion.free_checker()
    assert not all(free(q) for q in _dense(np.array([Q_A, Q_B])))


def test_self_clearance_sees_the_hand_in_the_base(robot: SimRobot) -> None:
    geom = ArmGeometry.for_robot(robot)
    assert geom is not None
    home = robot.arm_state().positions
    assert geom.self_clearance(home) > 0.0
    # the hand folded down behind the arm's mount: in the torso column or the base
    q = np.array([np.pi, 0.0, 0.0, -2.5, 0.0, 2.5, 0.78])
    assert geom.self_clearance(q) < 0.0


def test_frames_are_rigid_transforms() -> None:
    F = panda_frames(np.array([0.1, -0.3, 0.5, -1.2, 0.4, 1.5, -0.2]))
    for m in F:
        assert np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-12)
        assert m[3].tolist() == [0.0, 0.0, 0.0, 1.0]
