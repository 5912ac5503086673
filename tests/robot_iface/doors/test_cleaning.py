"""Door-handle cleaning rounds: tour, free-space paths, episodes, "not cleaned since"."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import numpy as np
import pytest

from knowledge import SemanticMap
from robot_iface._cli_demo import write_prior_map
from robot_iface.robot import BasePose
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.skills._cleaning import (
    FreeSpaceGrid,
    base_pose_for_handle,
    cleaning_round,
    plan_tour,
)

pytestmark = pytest.mark.sim


def _handles(smap: SemanticMap) -> dict[str, object]:
    return {h.iri: h for o in smap.list_objects() for h in smap.handles_of(o.iri)}


def test_tour_visits_every_goal_once_and_paths_avoid_the_objects() -> None:
    with SimRobot(SimConfig(kitchen="kitchen1", seed=0, renderer="tiny")) as robot:
        smap = SemanticMap.open("memory:")
        write_prior_map(smap, robot)
        X, Y = robot.world.kitchen.room_size
        grid = FreeSpaceGrid(smap, bounds=(0.0, 0.0, X, Y), cell_m=0.1, robot_radius_m=0.36)
        handles = _handles(smap)
        goals = {iri: base_pose_for_handle(h, 0.75) for iri, h in handles.items()}  # type: ignore[arg-type]
        order, length = plan_tour(grid, robot.base_pose().as_array(), goals)
        assert sorted(order) == sorted(goals) and length > 0
        pts, _ = grid.path(np.array([0.5, 0.5]), np.array([3.0, 2.0]))
        for p in pts[1:-1]:
            assert grid.free[grid.cell_of(p)]
        # the cabinets' footprints (y > 2.2 along the back wall) are not free
        i, j = np.floor((np.array([1.5, 3.0]) - grid.origin) / grid.cell).astype(int)
        assert not grid.free[i, j]
        assert grid.cell_of(np.array([1.5, 3.0])) != (i, j)  # the nearest free cell instead


def test_a_round_records_episodes_and_not_cleaned_since_returns_the_skipped_handles() -> None:
    with SimRobot(SimConfig(kitchen="kitchen1", seed=0, renderer="tiny")) as robot:
        smap = SemanticMap.open("memory:")
        write_prior_map(smap, robot)
        X, Y = robot.world.kitchen.room_size
        bounds = (0.0, 0.0, X, Y)
        handles = sorted(_handles(smap))
        low = [h for h in handles if "drawer" in h][:2]
        t0 = datetime.now(UTC)
        first = cleaning_round(
            smap, robot, bounds=bounds, rng=np.random.default_rng(0), handles=low, now=t0
        )
        assert sorted(first.order) == sorted(low)
        assert all(c.succeeded for c in first.cleanings), first.cleanings
        assert all(c.passes == 3 and c.base_moved_m < 0.01 for c in first.cleanings)
        skipped = sorted(set(handles) - set(low))
        assert sorted(smap.handles_not_cleaned_since(t0 - timedelta(seconds=1))) == skipped
        for c in first.cleanings:
            (ep,) = smap.episodes(c.handle)
            assert (
                ep.action == "clean" and ep.outcome == "succeeded" and "passes=3" in (ep.note or "")
            )
        # a round limited to the handles not cleaned in the last hour visits exactly the rest
        robot.reset_base(BasePose(1.5, 1.2, 1.5708))
        second = cleaning_round(
            smap, robot, bounds=bounds, rng=np.random.default_rng(0),
            not_cleaned_for=timedelta(hours=1), now=t0 + timedelta(minutes=5),
        )  # fmt: skip
        assert sorted(second.order) == skipped
        for c in second.cleanings:
            assert len(smap.episodes(c.handle)) == 1
        failed = sorted(c.handle for c in second.cleanings if not c.succeeded)
        assert sorted(smap.handles_not_cleaned_since(t0 - timedelta(seconds=1))) == failed
