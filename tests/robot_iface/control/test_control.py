"""Equilibrium-point controller and PID follower on the kinematic double."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import Pose
from articulation.errors import InvalidInputError
from robot_iface.control import (
    EquilibriumPointController,
    ImpedanceConfig,
    JointTrajectoryFollower,
    PidConfig,
    time_parameterize,
)
from tests.robot_iface.fakes import KinematicRobot


def test_equilibrium_point_moves_the_gripper_to_the_target() -> None:
    robot = KinematicRobot()
    ctrl = EquilibriumPointController(robot)
    start = robot.forward_kinematics()
    target = Pose(start.position + np.array([0.05, 0.03, -0.02]), start.quaternion)
    for _ in range(200):
        assert ctrl.command(target)
        robot.step(0.01)
    assert robot.forward_kinematics().isclose(target, atol_m=1e-3, atol_rad=1e-3)


def test_equilibrium_step_is_clipped_per_command() -> None:
    robot = KinematicRobot()
    cfg = ImpedanceConfig(max_joint_step_rad=0.01)
    ctrl = EquilibriumPointController(robot, cfg)
    q0 = ctrl.q_equilibrium
    start = robot.forward_kinematics()
    assert ctrl.command(Pose(start.position + np.array([0.2, 0.0, 0.0]), start.quaternion))
    assert np.max(np.abs(ctrl.q_equilibrium - q0)) <= 0.01 + 1e-12


def test_unreachable_equilibrium_is_refused_and_nothing_sent() -> None:
    robot = KinematicRobot()
    ctrl = EquilibriumPointController(robot)
    before = robot.commands
    assert not ctrl.command(Pose((5.0, 0.0, 0.8)))
    assert robot.commands == before


def test_impedance_config_validates() -> None:
    with pytest.raises(InvalidInputError, match="same length"):
        ImpedanceConfig(stiffness=(1.0, 2.0), damping=(1.0,))
    stiff, damp = ImpedanceConfig().gains(9)
    assert stiff.shape == (9,) and damp.shape == (9,)


def test_time_parameterize_respects_max_velocity() -> None:
    w = np.array([[0.0, 0.0], [0.4, 0.1], [0.4, 0.9]])
    t = time_parameterize(w, 0.4)
    assert t.tolist() == pytest.approx([0.0, 1.0, 3.0])


def test_pid_follower_reaches_goal_despite_a_load_bias() -> None:
    bias = np.array([0.05, -0.04, 0.03, 0.0, 0.02, 0.0])
    robot = KinematicRobot(bias=bias)
    q0 = robot.arm_state().positions.copy()
    goal = q0 + np.array([0.4, 0.2, -0.3, 0.2, 0.3, -0.2])
    waypoints = np.linspace(q0, goal, 9)
    seen: list[int] = []
    result = JointTrajectoryFollower(robot).follow(
        waypoints, on_waypoint=lambda i, state: seen.append(i)
    )
    assert result.completed, result
    assert seen == list(range(9))
    assert np.max(np.abs(robot.arm_state().positions - goal)) <= PidConfig().settle_tolerance_rad


def test_pid_without_integral_leaves_the_bias_error() -> None:
    bias = np.full(6, 0.06)
    robot = KinematicRobot(bias=bias)
    q0 = robot.arm_state().positions.copy()
    cfg = PidConfig(kp=0.0, ki=0.0, settle_timeout_s=0.5)
    result = JointTrajectoryFollower(robot, cfg).follow(np.array([q0, q0 + 0.1]))
    assert not result.completed and result.stop_reason == "timeout"


def test_pid_abort_check_stops_the_follower() -> None:
    robot = KinematicRobot()
    q0 = robot.arm_state().positions.copy()
    calls = {"n": 0}

    def abort(state: object) -> str | None:
        calls["n"] += 1
        return "too heavy" if calls["n"] > 5 else None

    result = JointTrajectoryFollower(robot).follow(np.array([q0, q0 + 0.5]), abort=abort)
    assert result.stop_reason == "too heavy" and not result.completed


def test_pid_rejects_bad_waypoints() -> None:
    robot = KinematicRobot()
    with pytest.raises(InvalidInputError, match=r"shape \(M, 6\)"):
        JointTrajectoryFollower(robot).follow(np.zeros((3, 4)))
