"""Test helpers: stand in front of an object and grasp its handle (uses ground truth)."""

from __future__ import annotations

import numpy as np

from articulation import Pose
from robot_iface.robot import BasePose
from robot_iface.sim import SimRobot

#: Gripper frame in the handle frame: approach into the front, fingers across the bar.
R_HANDLE_GRIPPER = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
STIFF = np.array([600.0, 600.0, 500.0, 500.0, 80.0, 80.0, 40.0])
DAMP = np.array([50.0, 50.0, 40.0, 40.0, 6.0, 6.0, 3.0])


def handle_grasp_pose(X_world_handle: Pose, *, back_m: float = 0.0) -> Pose:
    m = np.eye(4)
    m[:3, :3] = X_world_handle.rotation_matrix() @ R_HANDLE_GRIPPER
    m[:3, 3] = X_world_handle.position + X_world_handle.rotation_matrix()[:, 0] * back_m
    return Pose.from_matrix(m)


def stand_in_front(
    robot: SimRobot, object_id: str, *, distance_m: float = 0.75, side_m: float = 0.0
) -> None:
    gt = robot.world.ground_truth(object_id)
    X = gt.X_world_handle_closed
    normal = robot.world.kitchen.object(object_id).X_world_object().rotation_matrix()[:, 0]
    right = robot.world.kitchen.object(object_id).X_world_object().rotation_matrix()[:, 1]
    pos = X.position + normal * distance_m + right * side_m
    yaw = float(np.arctan2(-normal[1], -normal[0]))
    robot.reset_base(BasePose(pos[0], pos[1], yaw))
    robot.set_torso_height(float(np.clip(X.position[2] - 0.45, 0.0, 0.45)))


def move_gripper(robot: SimRobot, X_world_gripper: Pose, *, timeout_s: float = 10.0) -> bool:
    """Joint-space move to a gripper pose; waits until the joints settle (a weak arm is slow)."""
    X_base_gripper = robot.base_pose().as_pose().inverse() @ X_world_gripper
    q = robot.inverse_kinematics(X_base_gripper)
    if q is None:
        return False
    robot.command_arm(q, stiffness=STIFF, damping=DAMP)
    t0 = robot.now()
    while robot.now() - t0 < timeout_s:
        robot.step(0.1)
        state = robot.arm_state()
        if np.abs(state.positions - q).max() < 0.01 and np.abs(state.velocities).max() < 0.02:
            return True
    return False


def grasp_handle(robot: SimRobot, object_id: str, *, force_n: float = 60.0) -> bool:
    X = robot.world.handle_pose(object_id)
    robot.open_gripper()
    if not move_gripper(robot, handle_grasp_pose(X, back_m=0.12)):
        return False
    if not move_gripper(robot, handle_grasp_pose(X, back_m=0.0)):
        return False
    robot.close_gripper(force_n=force_n)
    return True
