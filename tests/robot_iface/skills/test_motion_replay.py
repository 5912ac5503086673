"""The joint-space replay along a known model (``follow_model``) on a kinematic double: a
part that meets its end stop just short of the goal is there (a drawer closed a little
before the model's q = 0); the same force far from the goal is too heavy and disagrees;
a hand that feels nothing while it moves has lost the part."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import PrismaticModel
from robot_iface.robot import Wrench
from robot_iface.skills import Motion, ReplayConfig, follow_model
from robot_iface.skills._failure import FailureMode
from robot_iface.skills._replay import local_ik
from tests.robot_iface.fakes import KinematicRobot


class EndStop(KinematicRobot):
    """The hand cannot pass the plane x = ``stop_x`` (world): the arm stays where it was
    and the wrist feels 60 N pushing back; before that the part's friction, 2 N."""

    def __init__(self, stop_x: float) -> None:
        super().__init__()
        self.stop_x = stop_x
        self.blocked = False

    def step(self, dt_s: float) -> None:
        q, dq, t = self._q.copy(), self._dq.copy(), self._t
        super().step(dt_s)
        self.blocked = bool(self.forward_kinematics().position[0] < self.stop_x)
        if self.blocked:
            self._q, self._dq, self._t = q, 0.0 * dq, t + dt_s

    def wrist_wrench(self) -> Wrench:
        return Wrench(np.array([60.0 if self.blocked else 2.0, 0.0, 0.0]), np.zeros(3))


def _pull_in(robot: KinematicRobot, length_m: float) -> tuple[PrismaticModel, float]:
    """A drawer model from the hand straight along -x (closing), and its goal."""
    X = robot.forward_kinematics()
    return PrismaticModel(X.position, np.array([-1.0, 0.0, 0.0]), X.quaternion), length_m


def test_a_force_at_the_end_stop_near_the_goal_is_the_goal() -> None:
    robot = EndStop(stop_x=0.0)
    x0 = float(robot.forward_kinematics().position[0])
    robot.stop_x = x0 - 0.09  # the part stops 1 cm short of the 10 cm goal
    model, goal = _pull_in(robot, 0.10)
    motion = Motion(robot, rng=np.random.default_rng(0))
    r = follow_model(motion, model, q_to=goal)
    assert r.failure is None, r.detail
    assert not r.disagrees
    assert "end stop" in r.detail


def test_a_force_far_from_the_goal_is_too_heavy_and_disagrees() -> None:
    robot = EndStop(stop_x=0.0)
    x0 = float(robot.forward_kinematics().position[0])
    robot.stop_x = x0 - 0.04  # blocked 6 cm short of the goal
    model, goal = _pull_in(robot, 0.10)
    motion = Motion(robot, rng=np.random.default_rng(0))
    r = follow_model(motion, model, q_to=goal)
    assert r.failure is FailureMode.TOO_HEAVY_DURING_MOTION, r.detail
    assert r.disagrees


def test_a_hand_that_feels_nothing_while_it_moves_has_lost_the_part() -> None:
    robot = EndStop(stop_x=-10.0)
    robot.wrist_wrench = lambda: Wrench(np.zeros(3), np.zeros(3))  # type: ignore[method-assign]
    model, goal = _pull_in(robot, 0.10)
    motion = Motion(robot, rng=np.random.default_rng(0))
    r = follow_model(motion, model, q_to=goal, config=ReplayConfig(max_regrasps=0))
    assert r.failure is FailureMode.SLIPPED_DURING_MOTION, r.detail
    assert "does not move with the hand" in r.detail
    assert r.q_reached < 0.06  # stopped after about 4 cm of free travel


def test_the_stiff_follower_is_still_there() -> None:
    robot = EndStop(stop_x=0.0)
    x0 = float(robot.forward_kinematics().position[0])
    robot.stop_x = x0 - 0.04
    model, goal = _pull_in(robot, 0.10)
    motion = Motion(robot, rng=np.random.default_rng(0))
    r = follow_model(motion, model, q_to=goal, config=ReplayConfig(compliant=False))
    assert r.failure is FailureMode.TOO_HEAVY_DURING_MOTION, r.detail
    assert "without progress" not in r.detail


def test_local_ik_tracks_a_nearby_pose_and_refuses_an_unreachable_one() -> None:
    robot = KinematicRobot()
    q0 = robot.arm_state().positions
    X = robot.forward_kinematics(q0)
    near = X.__class__(X.position + np.array([0.0, 0.02, -0.01]), X.quaternion)
    q = local_ik(robot, near, q0)
    assert q is not None
    assert np.linalg.norm(robot.forward_kinematics(q).position - near.position) < 0.002
    assert float(np.max(np.abs(q - q0))) < 0.2  # stays on the seed's branch
    far = X.__class__(np.array([5.0, 0.0, 0.8]), X.quaternion)
    assert local_ik(robot, far, q0) is None


def test_replay_config_refuses_inconsistent_bounds() -> None:
    from articulation.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="max_offset_m < disagreement_m"):
        ReplayConfig(max_offset_m=0.05, disagreement_m=0.04)
    with pytest.raises(InvalidInputError, match="pull_force_n < force_limit_n"):
        ReplayConfig(pull_force_n=50.0)
    with pytest.raises(InvalidInputError, match="finite and > 0"):
        ReplayConfig(stall_s=0.0)
