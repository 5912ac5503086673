"""The robot's own arm is found in the head scan, and the arm's clearance to its own body
with a torso lift matches the torso really lifted (simulator, deterministic)."""

from __future__ import annotations

import numpy as np
import pytest

from robot_iface.robot import BasePose
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.skills import scan_points
from robot_iface.skills._geometry import ArmGeometry, own_arm_points

pytestmark = [pytest.mark.sim]


def test_the_arms_own_links_seen_in_the_scan_are_found() -> None:
    # the eval's start pose in front of kitchen3's left-hinged door: the elbow, off the
    # line from the base to the hand, stays in the scan as obstacles beside the base
    # (operating the open door from the map, the base placement then found no way round
    # it); ``own_arm_points`` finds them, and nothing of the kitchen
    with SimRobot(SimConfig(kitchen="kitchen3", seed=0, renderer="tiny")) as robot:
        prior = next(
            o for o in robot.world.prior_map() if o.object_id == "kitchen3/door_left_hinged"
        )
        n = prior.X_world_handle.rotation_matrix()[:, 0]
        pos = prior.X_world_handle.position + n
        robot.reset_base(BasePose(float(pos[0]), float(pos[1]), float(np.arctan2(-n[1], -n[0]))))
        pts = scan_points(robot)
        assert len(pts) > 1000  # the kitchen is seen
        base = robot.base_pose()
        d = np.hypot(pts[:, 0] - base.x, pts[:, 1] - base.y)
        beside = (d < 0.6) & (pts[:, 2] <= 0.85)
        assert beside.sum() >= 3  # the elbow, seen by the head camera
        own = own_arm_points(robot, pts)
        assert np.all(own[beside])
        assert own.sum() < 60  # the arm only: the kitchen stays
        geo = ArmGeometry.for_robot(robot)
        assert geo is not None
        sph = geo.spheres_base(np.asarray(robot.arm_state().positions))
        centres = base.as_pose().transform_points(sph[:, :3])
        gap = np.linalg.norm(pts[:, None] - centres[None], axis=2) - sph[None, :, 3]
        assert np.array_equal(own, gap.min(axis=1) <= 0.05 + 1e-9)


def test_self_clearance_with_a_lift_matches_the_lifted_torso() -> None:
    with SimRobot(SimConfig(kitchen="kitchen1", seed=0, renderer="tiny")) as robot:
        robot.set_torso_height(0.1)
        geo = ArmGeometry.for_robot(robot)
        assert geo is not None
        rng = np.random.default_rng(0)
        lo, hi = (np.asarray(a) for a in robot.arm_joint_limits())
        qs = [rng.uniform(lo, hi) for _ in range(300)]
        predicted = [geo.self_clearance(q, lift_m=0.25) for q in qs]
        same = [geo.self_clearance(q) for q in qs]
        robot.set_torso_height(0.35)
        lifted = [geo.self_clearance(q) for q in qs]
        assert np.allclose(predicted, lifted, atol=2e-4)  # the torso stops within 0.1 mm
        # the lift matters where the arm reaches down to the base (the torso rises with it)
        assert np.max(np.abs(np.subtract(same, lifted))) > 0.02
