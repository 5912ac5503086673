"""Helpers of opening while learning: the closed front fitted to a scan, and the check
that a door's end of range is the robot's own base, the hand turn of a re-grasp (no
simulator: synthetic data, the kinematic double)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from articulation import Pose, RevoluteModel
from robot_iface.robot import BasePose
from robot_iface.skills import CollisionWorld, Motion
from robot_iface.skills._episode import (
    EpisodeConfig,
    ObjectPrior,
    _blocked_by_base,
    _closed_front_points,
    _falls_open,
    _grasp_open_part,
)
from robot_iface.skills._learn import OpenResult
from tests.robot_iface.fakes import KinematicRobot

#: A door front facing -y at y = 2.8, 0.6 m wide, 0.76 m tall, centre at z = 0.48.
_FRONT = Pose.from_xyz_rpy((1.2, 2.8, 0.48), (0.0, 0.0, -math.pi / 2))
_PRIOR = ObjectPrior(
    "door",
    "cabinet_door",
    _FRONT,
    (0.6, 0.76, 0.58),
    _FRONT @ Pose(np.array([0.04, 0.24, 0.22])),
)


def _true_front_cloud(rng: np.random.Generator, offset_m: float, yaw_rad: float) -> Any:
    """Points of a front `offset_m` out of the map's front and turned by `yaw_rad`, plus a
    handle bar 4 cm proud of it."""
    X_true = _FRONT @ Pose.from_xyz_rpy((offset_m, 0.0, 0.0), (0.0, 0.0, yaw_rad))
    yz = rng.uniform([-0.3, -0.38], [0.3, 0.38], size=(400, 2))
    face = np.column_stack([np.zeros(len(yz)), yz])
    bar = np.column_stack([np.full(30, 0.04), np.full(30, 0.24), rng.uniform(0.15, 0.29, 30)])
    pts = X_true.transform_points(np.concatenate([face, bar]))
    return X_true, pts + rng.normal(0.0, 0.002, pts.shape)


def test_closed_front_is_fitted_to_the_scan_not_the_map() -> None:
    rng = np.random.default_rng(0)
    X_true, cloud = _true_front_cloud(rng, 0.03, math.radians(3.0))
    pts = _closed_front_points(_PRIOR, cloud)
    # every sample point lies on the scanned front (within 4 mm), not on the map's
    depth = X_true.inverse().transform_points(pts)[:, 0]
    assert np.max(np.abs(depth)) < 0.004, depth
    depth_map = _FRONT.inverse().transform_points(pts)[:, 0]
    assert np.max(np.abs(depth_map)) > 0.02


def test_closed_front_falls_back_to_the_map_without_points() -> None:
    pts = _closed_front_points(_PRIOR, np.zeros((0, 3)))
    assert np.max(np.abs(_FRONT.inverse().transform_points(pts)[:, 0])) < 1e-9


class _Estimator:
    def __init__(self, traj: Any) -> None:
        self._traj = traj

    def trajectory(self) -> Any:
        return self._traj


class _State:
    def __init__(self, model: RevoluteModel) -> None:
        self.model = model


class _Robot:
    def __init__(self, base: BasePose) -> None:
        self._base = base

    def base_pose(self) -> BasePose:
        return self._base


def _door_stopped_at(q_stop: float) -> tuple[RevoluteModel, Any, OpenResult]:
    # hinged at the front's left edge (x = 0.9), the handle 0.54 m out; opens towards -y
    model = RevoluteModel(
        axis_point=np.array([0.9, 2.76, 0.7]),
        axis_direction=np.array([0.0, 0.0, -1.0]),
        radius=0.54,
        reference_direction=np.array([1.0, 0.0, 0.0]),
    )
    qs = np.linspace(0.0, q_stop, 30)
    traj = np.asarray(model.forward_many(qs))
    res = OpenResult(None, traj, q_stop, "revolute", 10.0, np.zeros(30), np.zeros(30), "end")
    res.extra["estimator_state"] = _State(model)
    return model, traj, res


def test_a_door_stopped_by_the_base_is_told_from_an_end_of_range() -> None:
    cfg = EpisodeConfig()
    _, traj, res = _door_stopped_at(0.6)
    # the handle at 0.6 rad stands near (1.35, 2.46); a base just beyond it is in the way
    in_the_way = _Robot(BasePose(1.45, 2.05, math.pi / 2))
    clear = _Robot(BasePose(2.3, 1.6, math.pi / 2))
    assert _blocked_by_base(in_the_way, _Estimator(traj), res, _PRIOR, cfg)  # type: ignore[arg-type]
    assert not _blocked_by_base(clear, _Estimator(traj), res, _PRIOR, cfg)  # type: ignore[arg-type]
    # beyond the success bar the stop is never the base's doing
    _, traj_far, res_far = _door_stopped_at(1.2)
    assert not _blocked_by_base(in_the_way, _Estimator(traj_far), res_far, _PRIOR, cfg)  # type: ignore[arg-type]


def test_only_a_door_about_a_horizontal_axis_falls_open() -> None:
    # a dishwasher's door turns about a horizontal axis: let go, gravity swings it open
    dishwasher = RevoluteModel(
        axis_point=np.array([1.2, 2.8, 0.1]),
        axis_direction=np.array([1.0, 0.0, 0.05]),
        radius=0.7,
        reference_direction=np.array([0.0, 0.0, 1.0]),
    )
    traj = np.asarray(dishwasher.forward_many(np.linspace(0.0, 1.08, 20)))
    res = OpenResult(None, traj, 1.08, "revolute", 10.0, np.zeros(20), np.zeros(20), "ik")
    res.extra["estimator_state"] = _State(dishwasher)
    assert _falls_open(res)
    _, _, cabinet = _door_stopped_at(1.08)  # a vertical hinge
    assert not _falls_open(cabinet)
    # no model yet, or a straight displacement: nothing to tell
    assert not _falls_open(OpenResult(None, traj, 0.1, "displacement", 1.0, traj, traj, ""))


class _GripsABar(KinematicRobot):
    """The kinematic double whose gripper closes on a 2 cm bar."""

    def close_gripper(self, *, force_n: float) -> None:
        self._width = 0.02


@pytest.mark.parametrize("keep_order", [False, True])
def test_a_regrasp_keeps_the_hand_turn_the_base_placement_verified(
    keep_order: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    from robot_iface.skills import _grasp

    robot = _GripsABar()
    motion = Motion(robot, world=CollisionWorld(), rng=np.random.default_rng(3))
    start = motion.X_world_gripper()
    # the hand turned a quarter turn about its approach axis: either half turn is in reach
    quarter = Pose(np.zeros(3), np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]))
    X_given = Pose(start.position + np.array([0.05, 0.0, -0.05]), start.quaternion) @ quarter
    solve = _grasp._solve

    def solve_spread(m: Motion, X_world: Pose, seed: Any = None, *a: Any, **k: Any) -> Any:
        # the given hand turn's grasp lies on another IK branch than its pre-grasp (a
        # bigger joint jump than the other turn's), as at the edge of the reach
        q = solve(m, X_world, seed, *a, **k)
        if q is not None and X_world.isclose(X_given, atol_m=1e-6, atol_rad=1e-6):
            q = q + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5])
        return q

    monkeypatch.setattr(_grasp, "_solve", solve_spread)
    g = _grasp_open_part(motion, X_given, EpisodeConfig(), None, keep_order=keep_order)
    assert g.failure is None, g.detail
    # the fingers hold the bar as given (kept order), or turned half a turn (smaller jump)
    y_got = motion.X_world_gripper().rotation_matrix()[:, 1]
    y_given = X_given.rotation_matrix()[:, 1]
    assert float(y_got @ y_given) == pytest.approx(1.0 if keep_order else -1.0, abs=0.05)
