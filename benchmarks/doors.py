"""Room-door behaviours and cleaning rounds: wall time per behaviour in the simulator.

Run: ``.venv/bin/python benchmarks/doors.py`` (``--quick`` for a smoke run).

Rows: each phase of ``open_room_door`` on a push door of ``rooms1`` (align, touch, find the
lever, probe its ends, twist, push test, push, traverse), the locked door (up to the
probe), a cleaning round over kitchen1's handles, and over rooms2's two rooms through the
doorway of its open door (with the grid and tour planning alone: no robot time). Each row shows the wall time, the
robot-clock time the behaviour took and the ratio of wall to robot time against the
baseline measured in the same run: bare physics (the robot holding still in the same
world, stepped for 10 s of robot time). A ratio above 1 is time spent outside physics
(perception, IK, planning, the map).

``--quick``: the locked door, a round over two handles, the rooms2 grid and tour.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
# the repository first, always: benchmarks/articulation.py must not shadow the package
sys.path[:] = [str(REPO), *(p for p in sys.path if p != str(REPO))]

from robot_iface.robot import BasePose  # noqa: E402
from robot_iface.sim import SimConfig, SimRobot  # noqa: E402
from robot_iface.skills._doors import open_room_door  # noqa: E402

CLICK_ERROR = np.array([0.0, 0.02, -0.015])


def baseline(kitchen: str, robot_s: float = 10.0) -> float:
    """Wall seconds per robot second of bare physics (the arm holding still)."""
    with SimRobot(SimConfig(kitchen=kitchen, seed=0, renderer="tiny")) as robot:
        q = np.asarray(robot.arm_state().positions)
        t0 = time.perf_counter()
        start = robot.now()
        while robot.now() - start < robot_s:
            robot.command_arm(q, stiffness=np.full(len(q), 300.0), damping=np.full(len(q), 20.0))
            robot.step(0.01)
        return (time.perf_counter() - t0) / (robot.now() - start)


def door_rows(name: str, traverse: bool) -> list[tuple[str, float, float]]:
    """(phase, wall s, robot s) of one attempt at a door of rooms1."""
    with SimRobot(SimConfig(kitchen="rooms1", seed=0, renderer="tiny")) as robot:
        d = robot.world.doors.spec(name)
        h = d.X_world_handle().position
        robot.reset_base(BasePose(h[0] - 1.1, h[1] + 0.05, 0.05))
        marks: list[tuple[str, float, float]] = []

        def mark(phase: str) -> None:
            marks.append((phase, time.perf_counter(), robot.now()))

        result = open_room_door(
            robot, h + CLICK_ERROR, rng=np.random.default_rng(0), traverse=traverse, on_phase=mark
        )
        mark("end")
        print(
            f"  {name}: {result.outcome.value} {result.failure_mode} "
            f"(peak {result.max_force_n:.1f} N)",
            file=sys.stderr,
        )
        return [
            (f"{name}: {a[0]}", b[1] - a[1], b[2] - a[2])
            for a, b in itertools.pairwise(marks)
            if a[0] != "done"
        ]


def cleaning_row(n_handles: int | None) -> tuple[str, float, float]:
    """(label, wall s, robot s) of a cleaning round over kitchen1."""
    from datetime import UTC, datetime

    from knowledge import SemanticMap
    from robot_iface._cli_demo import write_prior_map
    from robot_iface.skills._cleaning import cleaning_round

    with SimRobot(SimConfig(kitchen="kitchen1", seed=0, renderer="tiny")) as robot:
        smap = SemanticMap.open("memory:")
        write_prior_map(smap, robot)
        X, Y = robot.world.kitchen.room_size
        handles = sorted(h.iri for o in smap.list_objects() for h in smap.handles_of(o.iri))
        chosen = handles if n_handles is None else handles[:n_handles]
        t0, r0 = time.perf_counter(), robot.now()
        result = cleaning_round(
            smap,
            robot,
            bounds=(0.0, 0.0, X, Y),
            rng=np.random.default_rng(0),
            handles=chosen,
            now=datetime(2026, 1, 1, tzinfo=UTC),
        )
        done = sum(c.succeeded for c in result.cleanings)
        print(f"  cleaning: {done}/{len(chosen)} handles cleaned", file=sys.stderr)
        return (
            f"cleaning round ({len(chosen)} handles)",
            time.perf_counter() - t0,
            robot.now() - r0,
        )


def rooms_rows(full: bool) -> list[tuple[str, float, float]]:
    """(label, wall s, robot s): the rooms2 grid and tour planning, and (``full``) the round."""
    from datetime import UTC, datetime

    from knowledge import SemanticMap
    from robot_iface._cli_demo import write_prior_map
    from robot_iface.skills._cleaning import (
        FreeSpaceGrid,
        base_pose_for_handle,
        cleaning_round,
        plan_tour,
    )
    from robot_iface.skills._door_tasks import (
        door_plan_from_spec,
        write_door_opening,
        write_door_plan,
    )

    now = datetime(2026, 1, 1, tzinfo=UTC)
    with SimRobot(SimConfig(kitchen="rooms2", seed=0, renderer="tiny")) as robot:
        smap = SemanticMap.open("memory:")
        write_prior_map(smap, robot)
        (door,) = write_door_plan(
            smap, [door_plan_from_spec(d) for d in robot.world.kitchen.doors], seen_at=now
        )
        robot.world.doors.set_opening("rooms2/door_ab", 1.6)
        write_door_opening(smap, door, 1.6, seen_at=now, robot_id="benchmark")
        bounds = (0.0, 0.0, *robot.world.kitchen.room_size)
        handles = [h for o in smap.list_objects() for h in smap.handles_of(o.iri)]
        t0 = time.perf_counter()
        grid = FreeSpaceGrid(smap, bounds=bounds, cell_m=0.1, robot_radius_m=0.36)
        goals = {h.iri: base_pose_for_handle(h, 0.75) for h in handles}
        _, length = plan_tour(grid, robot.base_pose().as_array(), goals)
        rows = [(f"rooms2 grid + tour ({len(goals)} handles)", time.perf_counter() - t0, 0.0)]
        print(f"  rooms2 tour: {length:.2f} m", file=sys.stderr)
        if full:
            t0, r0 = time.perf_counter(), robot.now()
            result = cleaning_round(
                smap, robot, bounds=bounds, rng=np.random.default_rng(0), now=now
            )
            done = sum(c.succeeded for c in result.cleanings)
            doors = sum(len(c.doors) for c in result.cleanings)
            print(
                f"  rooms2 round: {done}/{len(handles)} cleaned, {doors} doorway(s) passed, "
                f"{len(result.unreachable)} unreachable",
                file=sys.stderr,
            )
            rows.append(
                (f"cleaning round rooms2 ({len(handles)} handles)", time.perf_counter() - t0,
                 robot.now() - r0)
            )  # fmt: skip
        return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--quick", action="store_true", help="locked door, two-handle round, rooms2 planning"
    )
    args = ap.parse_args(argv)
    base = baseline("rooms1", 2.0 if args.quick else 10.0)
    rows: list[tuple[str, float, float]] = []
    if not args.quick:
        rows += door_rows("door_push_right", traverse=True)
    rows += door_rows("door_locked", traverse=True)
    rows.append(cleaning_row(2 if args.quick else None))
    rows += rooms_rows(full=not args.quick)
    print(f"baseline: bare physics {base:.3f} wall s per robot s (rooms1)")
    print(f"{'behaviour':<34} {'wall s':>8} {'robot s':>8} {'wall/robot':>10} {'ratio':>7}")
    for label, wall, robot_s in rows:
        per = wall / robot_s if robot_s > 0 else float("nan")
        print(f"{label:<34} {wall:8.2f} {robot_s:8.2f} {per:10.3f} {per / base:7.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
