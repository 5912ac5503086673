"""RRT-Connect with shortcutting, and the perceived-world collision checker."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from articulation import Pose
from articulation.errors import InvalidInputError
from robot_iface.skills import (
    Box,
    CollisionWorld,
    GripperGeometry,
    PlannerConfig,
    arm_state_checker,
    plan_joint_path,
    shortcut_path,
)
from tests.robot_iface.fakes import KinematicRobot


def _wall_checker():  # a 2D joint space with a wall that has one gap
    def free(q: np.ndarray) -> bool:
        x, y = q
        return not (0.4 < x < 0.6 and not (0.8 < y < 0.95))

    return free


def _edges_free(path: np.ndarray, free, res: float = 0.01) -> bool:
    for a, b in itertools.pairwise(path):
        n = int(np.ceil(np.max(np.abs(b - a)) / res)) + 1
        if not all(free(a + (b - a) * t) for t in np.linspace(0, 1, n)):
            return False
    return True


def test_rrt_connect_finds_the_gap(rng: np.random.Generator) -> None:
    free = _wall_checker()
    path = plan_joint_path(
        np.array([0.1, 0.1]),
        np.array([0.9, 0.1]),
        free=free,
        lower=np.zeros(2),
        upper=np.ones(2),
        rng=rng,
        config=PlannerConfig(step_rad=0.1, resolution_rad=0.01),
    )
    assert path is not None
    assert np.allclose(path[0], [0.1, 0.1]) and np.allclose(path[-1], [0.9, 0.1])
    assert _edges_free(path, free)
    assert any(0.8 < p[1] < 0.95 for p in path)  # it went through the gap


def test_planner_returns_none_when_goal_is_in_collision(rng: np.random.Generator) -> None:
    path = plan_joint_path(
        np.array([0.1, 0.1]),
        np.array([0.5, 0.1]),
        free=_wall_checker(),
        lower=np.zeros(2),
        upper=np.ones(2),
        rng=rng,
    )
    assert path is None


def test_planner_returns_none_when_walled_off(rng: np.random.Generator) -> None:
    path = plan_joint_path(
        np.array([0.1, 0.1]),
        np.array([0.9, 0.1]),
        free=lambda q: not (0.4 < q[0] < 0.6),
        lower=np.zeros(2),
        upper=np.ones(2),
        rng=rng,
        config=PlannerConfig(step_rad=0.1, max_iterations=300),
    )
    assert path is None


def test_planner_is_deterministic_for_a_seed() -> None:
    args = dict(
        free=_wall_checker(),
        lower=np.zeros(2),
        upper=np.ones(2),
        config=PlannerConfig(step_rad=0.1),
    )
    a = plan_joint_path(
        np.array([0.1, 0.1]), np.array([0.9, 0.1]), rng=np.random.default_rng(1), **args
    )
    b = plan_joint_path(
        np.array([0.1, 0.1]), np.array([0.9, 0.1]), rng=np.random.default_rng(1), **args
    )
    assert a is not None and b is not None and np.array_equal(a, b)


def test_shortcut_never_lengthens_and_stays_free(rng: np.random.Generator) -> None:
    free = _wall_checker()
    zigzag = np.array([[0.1, 0.1], [0.3, 0.5], [0.1, 0.7], [0.3, 0.9], [0.7, 0.88], [0.9, 0.1]])
    short = shortcut_path(zigzag, free=free, rng=rng)

    def length(p: np.ndarray) -> float:
        return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))

    assert length(short) < length(zigzag)
    assert _edges_free(short, free)


def test_planner_rejects_mismatched_shapes(rng: np.random.Generator) -> None:
    with pytest.raises(InvalidInputError, match="share one shape"):
        plan_joint_path(
            np.zeros(2),
            np.zeros(3),
            free=lambda q: True,
            lower=np.zeros(2),
            upper=np.ones(2),
            rng=rng,
        )


def test_box_distance_signs() -> None:
    box = Box(Pose.from_xyz_rpy((1.0, 0.0, 0.5), (0, 0, np.pi / 2)), (0.1, 0.2, 0.5))
    d = box.distance([[1.0, 0.0, 0.5], [1.5, 0.0, 0.5], [1.0, 0.4, 0.5]])
    assert d[0] == pytest.approx(-0.1)  # inside, 0.1 from the nearest face
    assert d[1] == pytest.approx(0.3)  # the box's y half extent lies along world x
    assert d[2] == pytest.approx(0.3)
    with pytest.raises(InvalidInputError):
        Box(Pose.identity(), (-1.0, 1.0, 1.0))


def test_arm_planning_around_a_perceived_box(rng: np.random.Generator) -> None:
    robot = KinematicRobot()
    # a shelf in front of the robot, as the map knows it, plus a few cloud points
    shelf = Box(Pose((0.75, 0.0, 1.0)), (0.08, 0.25, 0.3), name="shelf")
    cloud = np.array([[0.75, 0.0, 1.35], [0.75, 0.1, 1.35]])
    world = CollisionWorld([shelf], cloud)
    geom = GripperGeometry(robot, offsets_m=(0.05,), radius_m=0.04)
    free = arm_state_checker(geom, world, Pose.identity())
    q_start = robot.inverse_kinematics(
        Pose((0.6, -0.45, 1.0), robot.forward_kinematics().quaternion)
    )
    q_goal = robot.inverse_kinematics(Pose((0.6, 0.45, 1.0), robot.forward_kinematics().quaternion))
    assert q_start is not None and q_goal is not None
    lo, hi = robot.arm_joint_limits()
    path = plan_joint_path(q_start, q_goal, free=free, lower=lo, upper=hi, rng=rng)
    assert path is not None
    assert _edges_free(path, free, res=0.02)
    # the straight joint-space line would cross the shelf
    assert not _edges_free(np.array([q_start, q_goal]), free, res=0.02)
    # the world without the shelf box still has the points
    assert len(world.without(["shelf"]).boxes) == 0
