"""Wall time per phase of the whole loop in the simulator.

One full explore (grasp, open while learning, close, re-open in joint space, close) of a
drawer and of a door, then a re-open and a close from the map alone. Each phase's wall time
(the explore's phases too, from a clock kept at every control cycle) is printed next to the
robot (simulated) time it covered, measured in the same run: the ratio wall / robot time
says how much slower than real time the loop runs here. ``planning`` is the wall time spent
in the whole-arm joint-space planner within each task (and the number of plans).

    .venv/bin/python benchmarks/tasks.py           # drawer and door
    .venv/bin/python benchmarks/tasks.py --quick   # the drawer only
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

# run as a script, this folder comes first on sys.path, and benchmarks/articulation.py
# would shadow the articulation package: look up the packages from the repository instead
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

from knowledge import SemanticMap  # noqa: E402
from robot_iface import tasks  # noqa: E402
from robot_iface._cli_demo import object_iri, write_prior_map  # noqa: E402
from robot_iface.sim import SimConfig, SimRobot  # noqa: E402
from robot_iface.skills import Motion, load_or_build_reachability_map  # noqa: E402
from robot_iface.tasks import TaskConfig  # noqa: E402

CASES = [("kitchen1", "drawer_top_left"), ("kitchen2", "door_right_hinged")]


class _Clock:
    """Pairs of (robot time, wall time) at every control cycle, to time phases in wall time."""

    def __init__(self, robot: SimRobot) -> None:
        self.robot = robot
        self.robot_s: list[float] = [robot.now()]
        self.wall_s: list[float] = [time.perf_counter()]
        self._step = robot.step

        def step(dt_s: float) -> None:
            self._step(dt_s)
            self.robot_s.append(robot.now())
            self.wall_s.append(time.perf_counter())

        robot.step = step  # type: ignore[method-assign]

    def mark(self) -> None:
        """A sample now (robot time may not have moved since the last one)."""
        self.robot_s.append(self.robot.now())
        self.wall_s.append(time.perf_counter())

    def wall(self, robot_s: float) -> float:
        """Wall time of the latest sample at or before ``robot_s``."""
        i = int(np.searchsorted(np.asarray(self.robot_s), robot_s, side="right")) - 1
        return self.wall_s[max(i, 0)]


class _PlanTimer:
    """Wall time spent in ``Motion.plan`` (the whole-arm RRT-Connect and its checks)."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self.calls = 0
        self._plan = Motion.plan
        timer = self

        def plan(motion: Motion, *args: Any, **kw: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return timer._plan(motion, *args, **kw)
            finally:
                timer.seconds += time.perf_counter() - t0
                timer.calls += 1

        Motion.plan = plan  # type: ignore[method-assign,assignment]

    def take(self) -> tuple[float, int]:
        out = (self.seconds, self.calls)
        self.seconds, self.calls = 0.0, 0
        return out


Row = tuple[str, float, float, str, str]


def run(kitchen: str, obj: str, cfg: TaskConfig, timer: _PlanTimer) -> list[Row]:
    rows: list[Row] = []
    with SimRobot(SimConfig(kitchen=kitchen, renderer="tiny")) as robot:
        clock = _Clock(robot)
        smap = SemanticMap.open("memory:")
        smap.init()
        write_prior_map(smap, robot)
        iri = object_iri(f"{kitchen}/{obj}")
        t0, s0 = time.perf_counter(), robot.now()
        load_or_build_reachability_map(robot, cfg.reachability, cache_dir=cfg.cache_dir)
        rows.append(("reachability map", time.perf_counter() - t0, robot.now() - s0, "", ""))
        for name, call in (
            ("explore (all phases)", lambda: tasks.explore(smap, robot, iri, config=cfg)),
            ("open from the map", lambda: tasks.open(smap, robot, iri, config=cfg)),
            ("close from the map", lambda: tasks.close(smap, robot, iri, config=cfg)),
        ):
            timer.take()
            clock.mark()
            t0, s0 = time.perf_counter(), robot.now()
            result = call()
            wall, sim = time.perf_counter() - t0, robot.now() - s0
            plan_s, plans = timer.take()
            outcome: str = result.episode.outcome
            if result.episode.failure_mode:
                outcome += f" ({result.episode.failure_mode})"
            rows.append((name, wall, sim, outcome, f"{plan_s:6.1f} s / {plans}"))
            for ph in result.phases if name.startswith("explore") else ():
                w = clock.wall(ph.end_s) - clock.wall(ph.start_s)
                rows.append((f"  {ph.name}", w, ph.end_s - ph.start_s, ph.outcome.value, ""))
        smap.close()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="the drawer only")
    args = parser.parse_args()
    cases = CASES[:1] if args.quick else CASES
    timer = _PlanTimer()
    with tempfile.TemporaryDirectory() as cache:
        cfg = TaskConfig(cache_dir=Path(cache))
        print(
            f"{'object':22} {'phase':24} {'wall s':>8} {'robot s':>8} {'wall/robot':>10}  "
            f"{'planning':>14}  outcome"
        )
        for kitchen, obj in cases:
            for name, wall, sim, outcome, planning in run(kitchen, obj, cfg, timer):
                ratio = wall / sim if sim > 0 and wall == wall else float("nan")
                wall_s = f"{wall:8.1f}" if wall == wall else f"{'-':>8}"
                ratio_s = f"{ratio:10.2f}" if ratio == ratio else f"{'-':>10}"
                print(
                    f"{obj:22} {name:24} {wall_s} {sim:8.1f} {ratio_s}  {planning:>14}  {outcome}"
                )


if __name__ == "__main__":
    main()
