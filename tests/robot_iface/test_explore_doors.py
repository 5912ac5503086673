"""Exploring unknown doors in the simulator succeeds: a left-hinged door, a fridge, a
dishwasher, and a door the arm cannot open far enough from one base pose.

Same setting and bar as ``test_explore_success.py`` (the robot starts 1 m in front of the
prior handle pose, ``explore_object`` runs up to the learned model, ground truth is read
here only, to judge): the learned model is revolute with the true axis direction, its
radius within 3 % of the truth, and the door was truly opened more than 60 degrees.
Deterministic: fixed world seeds, seeded generators.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from robot_iface.skills import ReachabilityMap
from robot_iface.skills._episode import ExploreOutcome
from tests.robot_iface.test_explore_success import DOOR_BAR_RAD, Trial, rmap

__all__ = ["rmap"]  # the module-scoped reachability map fixture, shared

pytestmark = [pytest.mark.sim, pytest.mark.slow]


@pytest.fixture
def trial(request: pytest.FixtureRequest) -> Iterator[Trial]:
    kitchen, name, seed = request.param
    t = Trial(kitchen, name, seed)
    yield t
    t.close()


def assert_door_learned(trial: Trial, out: ExploreOutcome) -> None:
    """Revolute, about the true axis, radius within 3 %, opened beyond 60 degrees, safe."""
    trial.assert_learned(out)
    assert out.selection is not None
    u = np.asarray(out.selection.best.parameters()["axis_direction"], dtype=np.float64)
    u_true = np.asarray(trial.truth.axis_direction_world, dtype=np.float64)
    assert abs(float(u @ u_true)) / float(np.linalg.norm(u)) > math.cos(math.radians(5.0)), u
    assert trial.reached > DOOR_BAR_RAD, math.degrees(trial.reached)


@pytest.mark.parametrize(
    "trial",
    [("kitchen2", "door_left_hinged", 0)],
    indirect=True,
    ids=["left_door"],
)
def test_left_hinged_door_is_opened_and_learned(trial: Trial, rmap: ReachabilityMap) -> None:
    out = trial.explore(rmap)
    assert_door_learned(trial, out)
    # hinged at the left edge of the front (seen from the front, which faces -y): x < handle
    axis = np.asarray(out.selection.best.parameters()["axis_point"])  # type: ignore[union-attr]
    assert axis[0] < trial.prior.X_world_handle.position[0] - 0.2


@pytest.mark.parametrize("trial", [("kitchen2", "fridge", 0)], indirect=True, ids=["fridge"])
def test_fridge_is_opened_past_the_bar_and_learned(trial: Trial, rmap: ReachabilityMap) -> None:
    # the tall, heavy fridge door: the base must leave it room and usually be re-placed
    out = trial.explore(rmap)
    assert_door_learned(trial, out)


@pytest.mark.parametrize(
    "trial", [("kitchen1", "dishwasher", 0)], indirect=True, ids=["dishwasher"]
)
def test_dishwasher_is_opened_past_the_bar_and_learned(trial: Trial, rmap: ReachabilityMap) -> None:
    # hinged at the bottom edge: a horizontal axis; the heavy door falls open once let go
    out = trial.explore(rmap)
    assert_door_learned(trial, out)
    u = np.asarray(out.selection.best.parameters()["axis_direction"])  # type: ignore[union-attr]
    assert abs(float(u[2])) < 0.1, u
    assert out.q_open is not None and out.q_closed is not None
    assert abs(out.q_open - out.q_closed) > DOOR_BAR_RAD


@pytest.mark.parametrize(
    "trial",
    [("kitchen1", "cabinet_door_middle", 0)],
    indirect=True,
    ids=["workspace_limited_door"],
)
def test_workspace_limited_door_is_finished_after_base_replacement(
    trial: Trial, rmap: ReachabilityMap
) -> None:
    # from the first base pose the arm runs out near 57 degrees; the base is re-placed, the
    # released door found by the camera and grasped again, and the opening continued
    out = trial.explore(rmap)
    assert len(out.bases) >= 2, out.phases[0].detail
    assert "base re-placed" in out.phases[0].detail
    assert_door_learned(trial, out)
    assert trial.reached > math.radians(75.0), math.degrees(trial.reached)
