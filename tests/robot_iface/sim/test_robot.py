"""SimRobot: the Robot protocol, kinematics, impedance control, base, gripper, determinism."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from articulation import Pose
from articulation.errors import InvalidInputError
from robot_iface.robot import BasePose, Robot
from robot_iface.sim import SimConfig, SimRobot

pytestmark = pytest.mark.sim


@pytest.fixture
def robot() -> Iterator[SimRobot]:
    with SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny")) as r:
        yield r


def test_implements_the_robot_protocol(robot: SimRobot) -> None:
    assert isinstance(robot, Robot)
    assert robot.robot_id == "sim_robot"
    assert len(robot.arm_joint_names) == 7
    lower, upper = robot.arm_joint_limits()
    assert np.all(lower < upper)


def test_arm_holds_still_under_gravity_compensation(robot: SimRobot) -> None:
    q0 = robot.arm_state().positions
    t0 = robot.now()
    for _ in range(100):
        robot.step(0.01)  # 2.4 physics steps per call: the remainder carries over
    assert robot.now() == pytest.approx(t0 + 1.0, abs=robot.world.time_step_s)
    assert np.abs(robot.arm_state().positions - q0).max() < 1e-3


def test_ik_inverts_fk_and_leaves_the_simulation_alone(robot: SimRobot) -> None:
    X = robot.forward_kinematics()
    target = Pose(X.position + np.array([0.05, -0.05, 0.05]), X.quaternion)
    q_before = robot.arm_state().positions
    t_before = robot.now()
    q = robot.inverse_kinematics(target)
    assert q is not None
    assert robot.forward_kinematics(q).isclose(target, atol_m=1e-3, atol_rad=1e-2)
    assert np.array_equal(robot.arm_state().positions, q_before)
    assert robot.now() == t_before
    assert robot.inverse_kinematics(Pose(np.array([3.0, 0.0, 1.0]))) is None


def test_impedance_command_reaches_the_equilibrium(robot: SimRobot) -> None:
    X = robot.forward_kinematics()
    target = Pose(X.position + np.array([0.1, 0.0, 0.1]), X.quaternion)
    q = robot.inverse_kinematics(target)
    assert q is not None
    robot.command_arm(q, stiffness=np.full(7, 300.0), damping=np.full(7, 20.0))
    robot.step(2.0)
    assert np.linalg.norm(robot.forward_kinematics().position - target.position) < 0.01
    with pytest.raises(InvalidInputError, match=r"q_equilibrium must have shape \(7\)"):
        robot.command_arm(q[:3], stiffness=np.ones(7), damping=np.ones(7))


def test_base_drives_in_free_space_and_is_blocked_by_the_counter(robot: SimRobot) -> None:
    assert robot.move_base(BasePose(1.2, 1.5, 1.0))
    here = robot.base_pose()
    assert (here.x, here.y, here.yaw) == pytest.approx((1.2, 1.5, 1.0), abs=0.01)
    # The counter fronts are at y = 2.8; the base is 0.56 m square.
    assert not robot.move_base(BasePose(1.2, 2.9, 1.5707963))
    assert 2.2 < robot.base_pose().y < 2.6
    # touching the counter where it was blocked, the base may not push further in, but it
    # may drive away (a door that swung against the base does not pin it)
    blocked = robot.base_pose()
    touching = BasePose(blocked.x, blocked.y + 0.01, blocked.yaw)
    robot.reset_base(touching)  # 1 cm further: pressed into the counter
    robot.step(0.05)
    assert not robot.move_base(BasePose(touching.x, touching.y + 0.05, touching.yaw))
    assert robot.base_pose().y == pytest.approx(touching.y, abs=0.01)
    assert robot.move_base(BasePose(touching.x, touching.y - 0.3, touching.yaw))
    assert robot.base_pose().y == pytest.approx(touching.y - 0.3, abs=0.01)


def test_torso_and_gripper(robot: SimRobot) -> None:
    robot.set_torso_height(0.3)
    assert robot.torso_height() == pytest.approx(0.3, abs=1e-3)
    robot.open_gripper(0.05)
    assert robot.gripper_width() == pytest.approx(0.05, abs=2e-3)
    robot.close_gripper(force_n=20.0)
    assert robot.gripper_width() < 2e-3
    robot.open_gripper()
    assert robot.gripper_width() == pytest.approx(0.08, abs=2e-3)


def _trajectory(seed: int) -> tuple[np.ndarray, np.ndarray]:
    with SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny", seed=seed)) as r:
        q = r.inverse_kinematics(
            Pose(
                r.forward_kinematics().position + np.array([0.1, 0.0, 0.1]),
                r.forward_kinematics().quaternion,
            )
        )
        assert q is not None
        r.command_arm(q, stiffness=np.full(7, 300.0), damping=np.full(7, 20.0))
        r.world.set_external_force("kitchen1/drawer_top_left", np.array([0.0, -10.0, 0.0]))
        rows = []
        for _ in range(50):
            r.step(0.01)
            rows.append(
                np.concatenate(
                    [r.arm_state().positions, [r.world.opening("kitchen1/drawer_top_left")]]
                )
            )
        depth = r.capture(low_res=True).depth_m
        return np.array(rows), depth


def test_same_spec_and_seed_give_the_same_trajectory_bit_for_bit() -> None:
    a, depth_a = _trajectory(3)
    b, depth_b = _trajectory(3)
    assert np.array_equal(a, b)
    assert np.array_equal(depth_a, depth_b, equal_nan=True)
    _, depth_c = _trajectory(4)
    assert not np.array_equal(depth_a, depth_c, equal_nan=True)


def test_point_head_centres_the_target_in_the_image(robot: SimRobot) -> None:
    k = robot.intrinsics()
    for target in ((1.5, 2.8, 0.6), (1.0, 2.8, 1.5), (2.2, 2.5, 0.2)):
        robot.point_head(np.array(target))
        p_cam = robot.X_world_camera().inverse().transform_points([target])[0]
        assert p_cam[2] > 0.5
        u = k.fx * p_cam[0] / p_cam[2] + k.cx
        v = k.fy * p_cam[1] / p_cam[2] + k.cy
        assert abs(u - k.cx) < 15 and abs(v - k.cy) < 15
