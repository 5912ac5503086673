"""Cleaning rounds over two rooms (rooms2): base paths through the doorway of a door known
open, the handles behind a closed or locked door reported unreachable, the map's walls."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta

import networkx as nx
import numpy as np
import pytest

from articulation import Pose
from articulation.errors import InvalidInputError, ShapeViolationError
from knowledge import HandleRecord, SemanticMap
from robot_iface._cli_demo import write_prior_map
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.sim._doors import DOOR_WALL_M
from robot_iface.skills._cleaning import FreeSpaceGrid, cleaning_round
from robot_iface.skills._door_tasks import (
    DoorPlan,
    door_plan_from_spec,
    doorways_of,
    record_door_result,
    write_door_opening,
    write_door_plan,
)
from robot_iface.skills._doors import DoorResult, DoorSurface
from robot_iface.skills._failure import FailureMode, SkillOutcome

pytestmark = pytest.mark.sim

BASE = "https://w3id.org/artimap/data/rooms2/"
DOOR = BASE + "door_ab"
BOUNDS = (0.0, 0.0, 8.0, 4.0)
ROOM_A = sorted(BASE + n + "/handle" for n in ("drawer_a", "cabinet_a"))
ROOM_B = sorted(BASE + n + "/handle" for n in ("drawer_b", "cabinet_b"))
T0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


@pytest.fixture
def rooms2() -> Iterator[tuple[SimRobot, SemanticMap]]:
    """rooms2 with its prior map: the cabinets and the door's floor plan (wall, doorway)."""
    with SimRobot(SimConfig(kitchen="rooms2", seed=0, renderer="tiny")) as robot:
        smap = SemanticMap.open("memory:")
        write_prior_map(smap, robot)
        plans = [door_plan_from_spec(d) for d in robot.world.kitchen.doors]
        assert write_door_plan(smap, plans, seen_at=T0) == [DOOR]
        yield robot, smap


def _grid(smap: SemanticMap, **kw: bool) -> FreeSpaceGrid:
    return FreeSpaceGrid(smap, bounds=BOUNDS, cell_m=0.1, robot_radius_m=0.36, **kw)


def test_the_map_has_the_wall_and_the_doorway_and_refuses_bad_ones(
    rooms2: tuple[SimRobot, SemanticMap],
) -> None:
    _, smap = rooms2
    (dw,) = doorways_of(smap)
    assert dw.door == DOOR and dw.wall_m == pytest.approx(4.0) and dw.width_m == pytest.approx(0.9)
    assert dw.wall_thickness_m == pytest.approx(DOOR_WALL_M)  # the simulated wall's
    assert (dw.hinge, dw.opens) == ("right", "push")
    assert np.allclose(dw.X_world_doorway.position[:2], (4.0, 2.0))
    assert dw.opening_rad is None and dw.state(1.2) == "unknown"
    write_door_opening(smap, DOOR, 1.6, seen_at=T0, robot_id="test")
    write_door_opening(smap, DOOR, 1.5, seen_at=T0 + timedelta(minutes=1), robot_id="test")
    (dw,) = doorways_of(smap)
    assert dw.opening_rad == pytest.approx(1.5) and dw.state(1.2) == "open"  # one value, the last
    with pytest.raises(InvalidInputError, match=r"\[0, pi\]"):
        write_door_opening(smap, DOOR, 4.0, seen_at=T0, robot_id="test")
    with pytest.raises(InvalidInputError, match="not a room door"):
        write_door_opening(smap, BASE + "drawer_a", 0.5, seen_at=T0, robot_id="test")
    with pytest.raises(ShapeViolationError):  # the shape: an opening in [0, pi]
        smap.sparql_update(
            f"PREFIX am: <https://w3id.org/artimap#> DELETE {{ <{DOOR}> am:doorOpening ?o }} "
            f'INSERT {{ <{DOOR}> am:doorOpening "-0.5"^^<http://www.w3.org/2001/XMLSchema#double> }} '
            f"WHERE {{ <{DOOR}> am:doorOpening ?o }}"
        )
    plan = door_plan_from_spec(rooms2[0].world.kitchen.doors[0])
    short = DoorPlan(plan.door, plan.kitchen, plan.X_world_doorway, 0.9, 2.05, 0.8, 0.1)
    with pytest.raises(InvalidInputError, match="longer than its doorway"):
        write_door_plan(smap, [short], seen_at=T0)
    assert doorways_of(smap)[0].wall_m == pytest.approx(4.0)  # unchanged


def test_a_path_between_rooms_goes_through_the_doorway_not_the_wall(
    rooms2: tuple[SimRobot, SemanticMap],
) -> None:
    _, smap = rooms2
    a, b = np.array([1.0, 1.0]), np.array([6.0, 1.0])  # either side of the wall at x = 4
    # never seen open: the doorway is wall
    closed = _grid(smap)
    assert closed.door_states == {DOOR: "unknown"} and not closed.reachable(a, b)
    with pytest.raises(nx.NetworkXNoPath):
        closed.path(a, b)
    write_door_opening(smap, DOOR, 1.6, seen_at=T0, robot_id="test")
    grid = _grid(smap)
    assert grid.door_states == {DOOR: "open"} and grid.reachable(a, b)
    cells = grid.path_cells(a, b)
    assert grid.doors_on(cells) == [DOOR]
    band = [c for c in cells if abs(grid.centre(c)[0] - 4.0) < 0.05 + 0.36]  # the inflated wall
    assert band and all(grid.doorway_cells[DOOR][c] for c in band)
    assert all(abs(grid.centre(c)[1] - 2.0) < 0.45 - 0.36 for c in band)  # in the doorway
    crossing = [c for c in cells if abs(grid.centre(c)[0] - 4.0) < 0.05]
    assert crossing, "the path crosses the wall's plane"
    pts, length = grid.path(a, b)
    via = np.array([4.0, 2.0])  # up to the doorway and back down, not straight through
    assert length > np.linalg.norm(via - a) + np.linalg.norm(b - via) - 0.1
    short = grid.shortcut(pts)
    assert 2 < len(short) < len(pts)
    assert all(grid.segment_free(p, q) for p, q in itertools.pairwise(short))
    assert not grid.segment_free(a, b)  # straight through the wall
    # the open leaf (hinged at y = 1.55, swung into room B) is an obstacle; so is the wall
    i, j = np.floor((np.array([4.5, 1.6]) - grid.origin) / grid.cell).astype(int)
    assert not grid.free[i, j]
    i, j = np.floor((np.array([4.0, 1.0]) - grid.origin) / grid.cell).astype(int)
    assert not grid.free[i, j]
    # seen locked (a door attempt's am:lockedSeen): not passable, whatever its opening
    smap.sparql_update(
        f"PREFIX am: <https://w3id.org/artimap#> INSERT DATA {{ <{DOOR}> am:lockedSeen true }}"
    )
    locked = _grid(smap)
    assert locked.door_states == {DOOR: "locked"} and not locked.reachable(a, b)
    assert _grid(smap, open_every_door=True).reachable(a, b)
    # seen open too little for the base
    write_door_opening(smap, DOOR, 0.3, seen_at=T0, robot_id="test")
    smap.sparql_update(
        f"PREFIX am: <https://w3id.org/artimap#> DELETE WHERE {{ <{DOOR}> am:lockedSeen ?l }}"
    )
    ajar = _grid(smap)
    assert ajar.door_states == {DOOR: "closed"} and not ajar.reachable(a, b)


def test_a_round_over_two_rooms_passes_the_doorway_and_cleans_every_handle(
    rooms2: tuple[SimRobot, SemanticMap],
) -> None:
    robot, smap = rooms2
    robot.world.doors.set_opening("rooms2/door_ab", 1.6)  # left open (and seen so)
    write_door_opening(smap, DOOR, 1.6, seen_at=T0, robot_id="test")
    # the door's lever as a door attempt writes it (found by touch, the leaf closed)
    X = robot.world.kitchen.doors[0].X_world_handle()
    smap.put(HandleRecord(DOOR + "/handle", DOOR, "lever", X, False), robot="test")
    result = cleaning_round(smap, robot, bounds=BOUNDS, rng=np.random.default_rng(0), now=T0)
    assert sorted(result.order) == sorted(ROOM_A + ROOM_B)
    (lever,) = result.unreachable  # swung away with the open leaf: not where the map has it
    assert lever.handle == DOOR + "/handle" and "open door's leaf" in lever.reason
    assert all(c.succeeded and c.passes == 3 for c in result.cleanings), result.cleanings
    assert all(c.base_moved_m < 0.01 for c in result.cleanings)
    # room A first (the robot starts there), then through the doorway, once
    assert sorted(result.order[:2]) == ROOM_A
    assert [c.doors for c in result.cleanings] == [(), (), (DOOR,), ()]
    assert robot.base_pose().x > 4.5  # ended in room B
    state = robot.world.doors.state("rooms2/door_ab")
    assert state.opening == pytest.approx(1.6, abs=0.01)  # the base passed the leaf untouched
    for c in result.cleanings:
        (ep,) = smap.episodes(c.handle)
        assert ep.action == "clean" and ep.outcome == "succeeded"
    assert smap.handles_not_cleaned_since(T0 - timedelta(seconds=1)) == [DOOR + "/handle"]


def test_a_closed_door_leaves_the_far_handles_unreachable_and_not_cleaned(
    rooms2: tuple[SimRobot, SemanticMap],
) -> None:
    robot, smap = rooms2
    write_door_opening(smap, DOOR, 0.0, seen_at=T0, robot_id="test")  # seen closed
    result = cleaning_round(smap, robot, bounds=BOUNDS, rng=np.random.default_rng(0), now=T0)
    assert sorted(result.order) == ROOM_A
    assert all(c.succeeded for c in result.cleanings), result.cleanings
    assert sorted(c.handle for c in result.unreachable) == ROOM_B
    for c in result.unreachable:
        assert c.doors == (DOOR,) and "closed" in c.reason and not c.succeeded
        (ep,) = smap.episodes(c.handle)
        assert ep.outcome == "failed" and ep.failure_mode == "blocked"
    assert robot.base_pose().x < 4.0 - 0.05 - 0.28  # never drove into the wall or the door
    state = robot.world.doors.state("rooms2/door_ab")
    assert state.latched and state.opening < 0.01  # nothing forced
    assert smap.handles_not_cleaned_since(T0 - timedelta(seconds=1)) == ROOM_B


def test_a_door_attempt_writes_how_it_left_the_leaf_for_the_grid(
    rooms2: tuple[SimRobot, SemanticMap],
) -> None:
    _, smap = rooms2
    a, b = np.array([1.0, 1.0]), np.array([6.0, 1.0])
    surface = DoorSurface(np.array([3.98, 2.0, 1.2]), np.array([-1.0, 0.0, 0.0]), 0.001, 500)
    base = {
        "phase": "done",
        "hinge": "right",
        "doorway_width_m": 0.905,
        "X_world_handle": Pose(np.array([3.92, 2.34, 1.0])),
        "surface": surface,
    }
    pulled = DoorResult(  # type: ignore[arg-type]
        outcome=SkillOutcome.SUCCEEDED, failure_mode=None, lever_direction="clockwise",
        pushable=False, opens="pull", traversed=True, opening_rad=1.5, **base,
    )  # fmt: skip
    record_door_result(smap, DOOR, pulled, robot_id="test", start=T0)
    (dw,) = doorways_of(smap)
    assert dw.opening_rad == pytest.approx(1.5) and dw.wall_m == pytest.approx(4.0)
    assert _grid(smap).reachable(a, b)
    locked = DoorResult(  # type: ignore[arg-type]
        outcome=SkillOutcome.FAILED, failure_mode=FailureMode.LOCKED, lever_direction=None,
        pushable=None, opens=None, locked=True, traversed=False, **base,
    )  # fmt: skip
    record_door_result(smap, DOOR, locked, robot_id="test", start=T0 + timedelta(hours=1))
    (dw,) = doorways_of(smap)
    assert dw.locked_seen and dw.opening_rad == 0.0 and dw.state(1.2) == "locked"
    grid = _grid(smap)
    assert grid.door_states == {DOOR: "locked"} and not grid.reachable(a, b)
