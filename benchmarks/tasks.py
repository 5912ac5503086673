"""Wall time per phase of the whole loop in the simulator.

One full explore (grasp, open while learning, close, re-open in joint space, close) of a
drawer and of a door, then a re-open and a close from the map alone. Each phase's wall time
is printed next to the robot (simulated) time it covered, measured in the same run: the
ratio wall / robot time says how much slower than real time the loop runs here.

    .venv/bin/python benchmarks/tasks.py           # drawer and door
    .venv/bin/python benchmarks/tasks.py --quick   # the drawer only
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

# run as a script, this folder comes first on sys.path, and benchmarks/articulation.py
# would shadow the articulation package: look up the packages from the repository instead
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

from knowledge import SemanticMap  # noqa: E402
from robot_iface import tasks  # noqa: E402
from robot_iface._cli_demo import object_iri, write_prior_map  # noqa: E402
from robot_iface.sim import SimConfig, SimRobot  # noqa: E402
from robot_iface.skills import load_or_build_reachability_map  # noqa: E402
from robot_iface.tasks import TaskConfig  # noqa: E402

CASES = [("kitchen1", "drawer_top_left"), ("kitchen2", "door_right_hinged")]


def run(kitchen: str, obj: str, cfg: TaskConfig) -> list[tuple[str, float, float, str]]:
    rows = []
    with SimRobot(SimConfig(kitchen=kitchen, renderer="tiny")) as robot:
        smap = SemanticMap.open("memory:")
        smap.init()
        write_prior_map(smap, robot)
        iri = object_iri(f"{kitchen}/{obj}")
        t0, s0 = time.perf_counter(), robot.now()
        load_or_build_reachability_map(robot, cfg.reachability, cache_dir=cfg.cache_dir)
        rows.append(("reachability map", time.perf_counter() - t0, robot.now() - s0, ""))
        for name, call in (
            ("explore (all phases)", lambda: tasks.explore(smap, robot, iri, config=cfg)),
            ("open from the map", lambda: tasks.open(smap, robot, iri, config=cfg)),
            ("close from the map", lambda: tasks.close(smap, robot, iri, config=cfg)),
        ):
            t0, s0 = time.perf_counter(), robot.now()
            result = call()
            wall, sim = time.perf_counter() - t0, robot.now() - s0
            rows.append((name, wall, sim, result.episode.outcome))
            for ph in result.phases if name.startswith("explore") else ():
                rows.append((f"  {ph.name}", float("nan"), ph.end_s - ph.start_s, ph.outcome.value))
        smap.close()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="the drawer only")
    args = parser.parse_args()
    cases = CASES[:1] if args.quick else CASES
    with tempfile.TemporaryDirectory() as cache:
        cfg = TaskConfig(cache_dir=Path(cache))
        print(
            f"{'object':22} {'phase':24} {'wall s':>8} {'robot s':>8} {'wall/robot':>10}  outcome"
        )
        for kitchen, obj in cases:
            for name, wall, sim, outcome in run(kitchen, obj, cfg):
                ratio = wall / sim if sim > 0 and wall == wall else float("nan")
                wall_s = f"{wall:8.1f}" if wall == wall else f"{'-':>8}"
                ratio_s = f"{ratio:10.2f}" if ratio == ratio else f"{'-':>10}"
                print(f"{obj:22} {name:24} {wall_s} {sim:8.1f} {ratio_s}  {outcome}")


if __name__ == "__main__":
    main()
