"""Scoring detected fronts against true front rectangles (IoU, one-to-one matching)."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import Pose
from robot_iface.eval._fronts import front_from_prior, front_iou, match_fronts

# fronts facing -y (yaw -pi/2), as in the seed kitchens
YAW = -np.pi / 2


def _front(x: float, z: float, w: float, h: float, *, y: float = 2.8, yaw: float = YAW):
    return front_from_prior(Pose.from_xyz_rpy((x, y, z), (0.0, 0.0, yaw)), (w, h))


def test_iou_of_identical_shifted_and_foreign_fronts() -> None:
    X = Pose.from_xyz_rpy((1.0, 2.8, 0.5), (0.0, 0.0, YAW))
    assert front_iou(_front(1.0, 0.5, 0.6, 0.4), X, (0.6, 0.4)) == pytest.approx(1.0)
    # shifted by half its width: overlap 0.3 x 0.4 over a union of 0.9 x 0.4
    assert front_iou(_front(1.3, 0.5, 0.6, 0.4), X, (0.6, 0.4)) == pytest.approx(1 / 3)
    # the top half only (a front seen up to its middle)
    assert front_iou(_front(1.0, 0.6, 0.6, 0.2), X, (0.6, 0.4)) == pytest.approx(0.5)
    # disjoint, on another plane, turned away: 0
    assert front_iou(_front(2.0, 0.5, 0.6, 0.4), X, (0.6, 0.4)) == 0.0
    assert front_iou(_front(1.0, 0.5, 0.6, 0.4, y=2.9), X, (0.6, 0.4)) == 0.0
    assert front_iou(_front(1.0, 0.5, 0.6, 0.4, yaw=0.0), X, (0.6, 0.4)) == 0.0


def test_two_fronts_merged_into_one_polygon_are_not_both_right() -> None:
    truths = {
        "left": (Pose.from_xyz_rpy((1.0, 2.8, 0.5), (0.0, 0.0, YAW)), (0.6, 0.4)),
        "right": (Pose.from_xyz_rpy((1.6, 2.8, 0.5), (0.0, 0.0, YAW)), (0.6, 0.4)),
    }
    merged = match_fronts([_front(1.3, 0.5, 1.2, 0.4)], truths)
    assert sum(m.front is not None for m in merged.values()) == 1  # one-to-one
    assert not any(m.right for m in merged.values())  # IoU 0.5 < 0.7
    split = match_fronts([_front(1.61, 0.5, 0.58, 0.38), _front(0.99, 0.49, 0.57, 0.37)], truths)
    assert all(m.right for m in split.values())
    assert split["left"].iou == pytest.approx((0.57 * 0.37) / (0.6 * 0.4), abs=0.03)
