"""A door opened in two grasps: the second holds the handle deeper in the hand, which then
turns against the leaf. Joining the pieces puts the second back where the first held the
handle, and the door's radius is fitted right (synthetic data, no simulator)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from articulation import select_model
from robot_iface.skills._episode import EpisodeConfig, _joined_pieces

_AXIS = np.array([0.9, 2.8, 0.7])
_RADIUS = 0.54


def _door_grasps(
    angles: np.ndarray, depth_m: float, hand_lag: float, rng: np.random.Generator
) -> np.ndarray:
    """Gripper poses (N, 7) holding a vertical bar on a leaf about a vertical axis at
    ``_AXIS``: the bar at ``_RADIUS``; the gripper point ``depth_m`` beyond the bar along
    the approach axis (the leaf's inward normal, turned back by ``hand_lag`` of the leaf's
    rotation since the first angle); 1 mm noise."""
    rows = []
    for a in angles:
        bar = _AXIS + _RADIUS * np.array([np.cos(a), np.sin(a), 0.0])
        yaw = a + np.pi / 2 - hand_lag * (a - angles[0])  # leaf normal, the hand lagging
        R = Rotation.from_euler("zyx", [yaw, 0.0, 0.0]) * Rotation.from_euler("y", np.pi / 2)
        tcp = bar + depth_m * R.apply([0.0, 0.0, 1.0]) + rng.normal(0.0, 0.001, 3)
        rows.append(np.concatenate([tcp, R.as_quat()]))
    return np.array(rows)


def _radius(traj: np.ndarray) -> float:
    best = select_model(traj, noise=EpisodeConfig().noise, rng=np.random.default_rng(0)).best
    assert best.kind == "revolute"
    return float(best.parameters()["radius"])


def test_a_deeper_regrasp_is_moved_back_and_the_radius_is_right() -> None:
    rng = np.random.default_rng(3)
    first = _door_grasps(np.radians(np.linspace(-4, -60, 150)), 0.004, 0.0, rng)
    second = _door_grasps(np.radians(np.linspace(-60, -95, 120)), 0.026, 0.6, rng)
    traj = np.concatenate([first, second])
    raw = _radius(traj)
    joined = _joined_pieces(traj, [len(first)], EpisodeConfig(), np.random.default_rng(0))
    assert np.array_equal(joined[: len(first)], traj[: len(first)])  # the first grasp stays
    assert np.array_equal(joined[:, 3:], traj[:, 3:])  # orientations untouched
    fixed = _radius(joined)
    # joined: within 0.5 % of the bar's radius (plus the first grasp's 4 mm); raw: off
    assert abs(fixed - _RADIUS) < 0.005 * _RADIUS + 0.004, fixed
    assert abs(raw - _RADIUS) > 3 * abs(fixed - _RADIUS), (raw, fixed)


def test_a_piece_held_as_the_first_is_left_alone() -> None:
    rng = np.random.default_rng(4)
    first = _door_grasps(np.radians(np.linspace(-4, -60, 150)), 0.004, 0.0, rng)
    second = _door_grasps(np.radians(np.linspace(-60, -95, 120)), 0.004, 0.0, rng)
    traj = np.concatenate([first, second])
    joined = _joined_pieces(traj, [len(first)], EpisodeConfig(), np.random.default_rng(0))
    assert np.allclose(joined, traj, atol=2e-3)
    # nothing to join: no re-grasp, or a piece too short to tell
    assert np.array_equal(_joined_pieces(traj, [], EpisodeConfig(), np.random.default_rng(0)), traj)
    assert np.array_equal(
        _joined_pieces(traj, [len(traj) - 5], EpisodeConfig(), np.random.default_rng(0)), traj
    )
