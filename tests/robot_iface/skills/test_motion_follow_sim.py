"""The compliant joint-space follower (``follow_model``) in the seeded simulator.

A door model whose radius is 1.5 cm off (the circle still passes the grasp, its centre
moved: what a fit of a short arc gives) is followed past 60 degrees with the wrist force
kept moderate (the stiff PID follower of the samples alone pulled 26-28 N at the same
angle, and 45 N and more at 87 degrees in the cabinets protocol). A handle let go
mid-follow, and a grasp loss the fingers cannot carry, end as slips, not as success.
Setup (base pose, grasp, the model) uses the ground truth; the follower sees only the
``Robot`` protocol.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from articulation import PrismaticModel, RevoluteModel
from robot_iface.robot import BasePose
from robot_iface.sim import FaultInjector, GraspLoss, SimConfig, SimRobot
from robot_iface.skills import Motion, ReplayConfig, follow_model
from robot_iface.skills._failure import FailureMode
from robot_iface.skills._replay import Observation
from tests.robot_iface.sim.helpers import grasp_handle, stand_in_front

pytestmark = pytest.mark.sim

DOOR = "kitchen1/cabinet_door_middle"
HEAVY = "kitchen3/drawer_heavy"


def _robot(kitchen: str) -> SimRobot:
    return SimRobot(SimConfig(kitchen=kitchen, renderer="tiny", seed=0))


@pytest.fixture
def door() -> Iterator[SimRobot]:
    """kitchen1's middle door grasped from a base pose that reaches about 65 degrees."""
    robot = _robot("kitchen1")
    stand_in_front(robot, DOOR, distance_m=0.85, side_m=-0.4)
    b = robot.base_pose()
    robot.reset_base(BasePose(b.x, b.y, b.yaw - 0.5))
    assert grasp_handle(robot, DOOR)
    yield robot
    robot.close()


def _door_model(robot: SimRobot, motion: Motion, radius_error_m: float) -> RevoluteModel:
    """The door's model through the grasp, its radius ``radius_error_m`` off (test setup)."""
    gt = robot.world.ground_truth(DOOR)
    X = motion.X_world_gripper()
    axis = np.asarray(gt.axis_direction_world, dtype=float)
    p = X.position - gt.axis_point_world
    foot = gt.axis_point_world + axis * float(p @ axis)
    radial = X.position - foot
    u = radial / np.linalg.norm(radial)
    r = float(np.linalg.norm(radial))
    return RevoluteModel(
        foot - radius_error_m * u, axis, r + radius_error_m, radial, has_orientation=False
    )


def _opening_deg(robot: SimRobot, obj: str) -> float:
    return float(np.degrees(robot.world.ground_truth(obj).opening))


@pytest.mark.parametrize("radius_error_m", [0.015, -0.015])
def test_a_door_model_off_by_1_5_cm_is_followed_past_60_degrees_with_a_moderate_force(
    door: SimRobot, radius_error_m: float
) -> None:
    motion = Motion(door, rng=np.random.default_rng(0))
    model = _door_model(door, motion, radius_error_m)
    r = follow_model(motion, model, q_to=1.1)
    assert r.failure is None, r.detail
    assert not r.disagrees
    assert _opening_deg(door, DOOR) > 60.0
    assert r.max_force_n < 15.0, r.max_force_n  # the limit is 45 N; stiff: 26-28 N here
    assert door.gripper_width() > 0.01  # still holding the bar


def test_a_handle_let_go_mid_follow_is_a_slip_not_success(door: SimRobot) -> None:
    motion = Motion(door, rng=np.random.default_rng(0))
    model = _door_model(door, motion, 0.0)

    def let_go(obs: Observation) -> None:
        if obs.index == 8:  # about 17 degrees
            door.open_gripper()

    cfg = ReplayConfig(max_regrasps=0)
    r = follow_model(motion, model, q_to=1.1, on_observation=let_go, config=cfg)
    assert r.failure is FailureMode.SLIPPED_DURING_MOTION, r.detail
    assert "opened" in r.detail
    assert r.steps_done < r.steps_total
    opening = _opening_deg(door, DOOR)
    assert opening < 30.0
    assert abs(np.degrees(r.q_reached) - opening) < 5.0  # where the part was let go


def test_a_grasp_loss_the_pads_still_carry_is_not_a_slip(door: SimRobot) -> None:
    """Frictionless pads still hold a bar pulled across them: the door opens."""
    motion = Motion(door, rng=np.random.default_rng(0))
    model = _door_model(door, motion, 0.0)
    with FaultInjector(door, GraspLoss(), opened=(DOOR, 0.3)) as inj:
        r = follow_model(motion, model, q_to=1.1)
        assert inj.fired
    assert r.failure is None, r.detail
    assert _opening_deg(door, DOOR) > 60.0


def test_a_grasp_loss_mid_follow_on_a_heavy_drawer_is_a_slip() -> None:
    robot = _robot("kitchen3")
    try:
        stand_in_front(robot, HEAVY, distance_m=0.75)
        assert grasp_handle(robot, HEAVY)
        motion = Motion(robot, rng=np.random.default_rng(0))
        X = motion.X_world_gripper()
        gt = robot.world.ground_truth(HEAVY)
        model = PrismaticModel(
            X.position, gt.axis_direction_world, X.quaternion, has_orientation=False
        )
        cfg = ReplayConfig(max_regrasps=0)
        with FaultInjector(robot, GraspLoss(), at_s=0.5) as inj:
            r = follow_model(motion, model, q_to=0.2, config=cfg)
            assert inj.fired
        assert r.failure in {FailureMode.SLIPPED_AT_START, FailureMode.SLIPPED_DURING_MOTION}, (
            r.detail
        )
        assert "closed" in r.detail
        assert robot.world.ground_truth(HEAVY).opening < 0.01
    finally:
        robot.close()
