"""Kitchen physics: breakaway forces, self-closing drawers, heavy drawers, friction grasps."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from articulation import Pose
from robot_iface.sim import SimConfig, SimRobot, SimWorld, kitchen_names, load_kitchen
from tests.robot_iface.sim.helpers import (
    DAMP,
    STIFF,
    grasp_handle,
    handle_grasp_pose,
    stand_in_front,
)

pytestmark = pytest.mark.sim

#: Motion that counts as "moved" (m or rad) and that counts as "still".
MOVED, STILL = 2e-3, 2e-4


def _push(world: SimWorld, object_id: str, force_n: float, seconds: float) -> float:
    world.set_opening(object_id, 0.0)
    direction = world.opening_direction_world(object_id)
    world.set_external_force(object_id, force_n * direction)
    for _ in range(round(seconds / world.time_step_s)):
        world.step()
    world.set_external_force(object_id, None)
    opened = world.opening(object_id)
    world.set_opening(object_id, 0.0)
    return opened


@pytest.mark.parametrize("name", kitchen_names())
def test_every_object_moves_above_its_breakaway_force_and_not_below(name: str) -> None:
    with SimWorld(load_kitchen(name)) as world:
        for obj in world.kitchen.objects:
            f = obj.breakaway_force_n()
            below = _push(world, obj.object_id, 0.85 * f, 0.4)
            above = _push(world, obj.object_id, 1.15 * f + 0.5, 0.4)
            assert below < STILL, f"{obj.object_id} moved {below} under 0.85 x {f:.1f} N"
            assert above > MOVED, f"{obj.object_id} moved only {above} under 1.15 x {f:.1f} N"


def test_self_closing_drawers_close_and_plain_ones_stay_open() -> None:
    with SimWorld(load_kitchen("kitchen1")) as world:
        world.set_opening("kitchen1/drawer_middle_left", 0.3)  # spring-loaded
        world.set_opening("kitchen1/drawer_top_left", 0.3)  # no spring
        for _ in range(round(3.0 / world.time_step_s)):
            world.step()
        assert world.opening("kitchen1/drawer_middle_left") < 2e-3
        assert world.opening("kitchen1/drawer_top_left") == pytest.approx(0.3, abs=1e-3)


def test_bottom_hinged_door_falls_open_against_its_spring_once_past_the_latch() -> None:
    with SimWorld(load_kitchen("kitchen1")) as world:
        oid = "kitchen1/dishwasher"
        world.set_opening(oid, 0.6)
        for _ in range(round(3.0 / world.time_step_s)):
            world.step()
        q = world.opening(oid)
        # Gravity and the counterbalance spring hold it partly open (friction keeps it there).
        assert q > 0.6
        gt = world.ground_truth(oid)
        assert gt.joint_type == "revolute" and gt.hinge == "bottom"
        assert abs(gt.axis_direction_world[2]) < 1e-9


def _pull_hard(robot: SimRobot, object_id: str, *, back_m: float, seconds: float) -> float:
    """Move the equilibrium straight out from the closed handle in 1 cm steps; peak pull (N)."""
    X = robot.world.handle_pose(object_id)
    X_world_base = robot.base_pose().as_pose()
    q = robot.arm_state().positions
    peak = 0.0
    steps = max(1, round(back_m / 0.01))
    for i in range(1, steps + 1):
        target = X_world_base.inverse() @ handle_grasp_pose(X, back_m=back_m * i / steps)
        q_next = robot.inverse_kinematics(target, q_seed=q)
        assert q_next is not None
        q = q_next
        robot.command_arm(q, stiffness=STIFF, damping=DAMP)
        for _ in range(max(1, round(seconds / steps / 0.05))):
            robot.step(0.05)
            peak = max(peak, float(robot.wrist_wrench().force[2]))
    return peak


@pytest.mark.parametrize("name", ["kitchen3", "kitchen5"])
def test_heavy_drawers_do_not_move_at_the_default_profiles_maximum_pull(name: str) -> None:
    with SimRobot(SimConfig(kitchen=name, renderer="tiny")) as robot:
        oid = f"{name}/drawer_heavy"
        assert robot.world.ground_truth(oid).breakaway_force_n > 50.0
        stand_in_front(robot, oid, distance_m=0.72)
        assert grasp_handle(robot, oid, force_n=80.0)
        peak = _pull_hard(robot, oid, back_m=0.25, seconds=1.5)
        assert 30.0 < peak < 60.0  # it really pulled, at the limit of its joint torques
        assert robot.world.opening(oid) < 1e-3
        assert robot.gripper_width() > 5e-3  # still holding: too weak, not slipping


def test_the_strong_profile_opens_the_heavy_drawer() -> None:
    with SimRobot(SimConfig(kitchen="kitchen3", renderer="tiny", strength="strong")) as robot:
        oid = "kitchen3/drawer_heavy"
        stand_in_front(robot, oid, distance_m=0.72)
        assert grasp_handle(robot, oid, force_n=120.0)
        _pull_hard(robot, oid, back_m=0.12, seconds=1.5)
        assert robot.world.opening(oid) > 0.02


@pytest.mark.parametrize(("grip_n", "slips"), [(8.0, True), (70.0, False)])
def test_gripped_bar_slips_beyond_the_grip_friction_limit_and_holds_below(
    grip_n: float, slips: bool
) -> None:
    with SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny")) as robot:
        oid = "kitchen1/drawer_top_left"
        robot.world.set_locked(oid, True)
        stand_in_front(robot, oid, distance_m=0.8)
        assert grasp_handle(robot, oid, force_n=grip_n)
        holding = robot.gripper_width()
        assert 0.012 < holding < 0.018  # on the bar (0.014 m across)
        # Friction can hold 2 * mu * grip = 2 * (1.0 * 0.8) * grip: 12.8 N or 112 N.
        before = _gripper_in_handle(robot, oid)
        peak = _pull_hard(robot, oid, back_m=0.05, seconds=1.5)
        slip = float(np.linalg.norm(_gripper_in_handle(robot, oid) - before))
        lost = robot.gripper_width() < 0.008
        if slips:
            assert slip > 0.01 or lost, (slip, peak)
            assert peak < 25.0  # it could never pull harder than friction held
        else:
            assert slip < 3e-3 and not lost, (slip, peak)
            assert peak > 25.0


def _gripper_in_handle(robot: SimRobot, object_id: str) -> np.ndarray:
    X_world_gripper = robot.base_pose().as_pose() @ robot.forward_kinematics()
    return (robot.world.handle_pose(object_id).inverse() @ X_world_gripper).position


def test_wrist_wrench_reads_zero_in_free_space_and_the_pull_when_holding() -> None:
    with SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny")) as robot:
        free = robot.wrist_wrench()
        assert free.frame == "gripper"
        assert np.linalg.norm(free.force) < 1e-6
        oid = "kitchen1/drawer_top_left"
        robot.world.set_locked(oid, True)
        stand_in_front(robot, oid, distance_m=0.8)
        assert grasp_handle(robot, oid, force_n=60.0)
        _pull_hard(robot, oid, back_m=0.02, seconds=1.0)
        w = robot.wrist_wrench()
        # Pulling out (-z of the gripper): the handle pulls the gripper back along +z.
        assert w.force[2] > 20.0
        assert abs(w.force[0]) < 0.5 * w.force[2]


def _twist_gripped_bar(round_bar: bool, torque_nm: float) -> float:
    """Grip a free bar (round 12 mm, or flat 25 x 14 mm) at 40 N, twist it about its axis.

    Returns how far (rad) the bar turned in the hand about its axis in 0.5 s.
    """
    with SimRobot(SimConfig(kitchen="kitchen1", renderer="tiny")) as robot:
        c = robot.world.client
        X = robot.base_pose().as_pose() @ robot.forward_kinematics()
        axis = X.rotation_matrix()[:, 0]  # across the fingers and the approach
        if round_bar:
            shape = p.createCollisionShape(
                p.GEOM_CYLINDER, radius=0.006, height=0.2, physicsClientId=c
            )
            rot = Pose.from_xyz_rpy((0, 0, 0), (0.0, np.pi / 2, 0.0))  # cylinder z -> gripper x
        else:
            shape = p.createCollisionShape(
                p.GEOM_BOX, halfExtents=[0.1, 0.007, 0.0125], physicsClientId=c
            )
            rot = Pose.identity()
        X_bar = X @ rot
        bar = p.createMultiBody(
            0.2, shape, -1, X_bar.position.tolist(), X_bar.quaternion.tolist(), physicsClientId=c
        )
        p.changeDynamics(bar, -1, lateralFriction=0.8, spinningFriction=0.0, physicsClientId=c)
        robot.close_gripper(force_n=40.0)
        robot.step(0.5)

        def bar_in_hand() -> Pose:
            pos, orn = p.getBasePositionAndOrientation(bar, physicsClientId=c)
            X_now = robot.base_pose().as_pose() @ robot.forward_kinematics()
            return X_now.inverse() @ Pose(np.array(pos), np.array(orn))

        before = bar_in_hand()
        for _ in range(round(0.5 / robot.world.time_step_s)):
            p.applyExternalTorque(
                bar, -1, (torque_nm * axis).tolist(), p.WORLD_FRAME, physicsClientId=c
            )
            robot.step(robot.world.time_step_s)
        after = bar_in_hand()
        # The turn about the bar's own axis (gripper x), not settling about other axes.
        turn = (after.rotation * before.rotation.inv()).as_rotvec()
        return abs(float(turn[0]))


def test_a_gripped_round_bar_rolls_under_a_small_twist_and_rests_without_one() -> None:
    # A line contact on a round bar resists twisting only by (tiny) spinning friction.
    assert _twist_gripped_bar(round_bar=True, torque_nm=0.0) < 0.01
    assert _twist_gripped_bar(round_bar=True, torque_nm=0.1) > 0.3


@pytest.mark.parametrize("name", kitchen_names())
def test_every_object_moves_clear_of_the_rest_of_the_kitchen_over_its_range(name: str) -> None:
    with SimWorld(load_kitchen(name)) as world:
        c = world.client
        for obj in world.kitchen.objects:
            body = world.bodies[obj.object_id]
            for q in np.linspace(obj.limits[0], obj.limits[1], 7):
                world.set_opening(obj.object_id, float(q))
                p.performCollisionDetection(physicsClientId=c)
                hits = [
                    cp
                    for cp in p.getContactPoints(bodyA=body, physicsClientId=c)
                    if cp[2] != body and cp[8] < -1e-3
                ]
                assert not hits, f"{obj.object_id} at q = {q:.2f} hits body {hits[0][2]}"
            world.set_opening(obj.object_id, 0.0)
