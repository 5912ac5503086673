"""Grasp-pose geometry, the failure-mode list, and motions on the kinematic double."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import Pose
from robot_iface.skills import CollisionWorld, FailureMode, Motion, gripper_pose_for_handle
from tests.robot_iface.fakes import KinematicRobot


@pytest.mark.parametrize("flip", [False, True])
def test_gripper_approaches_against_the_front_normal(flip: bool) -> None:
    # a vertical bar on a front facing -y
    X_world_handle = Pose.from_xyz_rpy((1.0, 2.0, 0.8), (np.pi / 2, 0.0, -np.pi / 2))
    R_h = X_world_handle.rotation_matrix()
    R_g = gripper_pose_for_handle(X_world_handle, flip=flip).rotation_matrix()
    assert np.allclose(R_g[:, 2], -R_h[:, 0])  # approach into the front
    assert abs(R_g[:, 1] @ R_h[:, 1]) < 1e-9  # fingers close across the bar
    assert abs(R_g[:, 1][2]) < 1e-9  # a vertical bar is gripped with horizontal fingers
    assert np.isclose(np.linalg.det(R_g), 1.0)


def test_failure_modes_are_the_closed_list() -> None:
    assert [m.iri_name for m in FailureMode] == [
        "HandleNotFound",
        "GraspFailed",
        "SlippedAtStart",
        "SlippedDuringMotion",
        "TooHeavyAtStart",
        "TooHeavyDuringMotion",
        "Locked",
        "Blocked",
        "WorkspaceLimit",
        "IKFailure",
        "Timeout",
        "NotPushable",
        "ContactLost",
        "RobotFault",
    ]


def test_motion_straight_and_planned_moves_on_the_double(rng: np.random.Generator) -> None:
    robot = KinematicRobot()
    motion = Motion(robot, world=CollisionWorld(), rng=rng)
    start = motion.X_world_gripper()
    goal = Pose(start.position + np.array([0.1, 0.05, 0.0]), start.quaternion)
    reached, stopped = motion.move_straight(goal)
    assert reached and not stopped
    q_home = np.array([0.0, 0.3, 1.2, 0.0, 1.0, 0.0])
    assert motion.move_joints(q_home)
    assert np.max(np.abs(robot.arm_state().positions - q_home)) < 0.03
    motion.safe_stop(q_home)
    assert robot.gripper_width() == pytest.approx(0.08)
