"""Helpers of opening while learning: the closed front fitted to a scan, and the check
that a door's end of range is the robot's own base (no simulator: synthetic data)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from articulation import Pose, RevoluteModel
from robot_iface.robot import BasePose
from robot_iface.skills._episode import (
    EpisodeConfig,
    ObjectPrior,
    _blocked_by_base,
    _closed_front_points,
    _falls_open,
)
from robot_iface.skills._learn import OpenResult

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
