"""``artimap demo``: the whole loop in a simulated seed kitchen.

Explores every reachable object the map does not know yet (grasp, open while learning,
close, re-open in joint space, close) and re-opens and closes each learned one from the
map alone (a fresh base placement and grasp, the stored model followed in joint space; the
moving part is reconstructed from the head camera on the way), one object after the
other: an object's from-map phase runs right after its exploration, before the next
object is explored (a part an exploration leaves open, e.g. a dishwasher door fallen
fully open in front of the counter, blocked the base's way to the objects before it when
all from-map phases ran after all explorations). Prints a table per object
with the error against the simulator's ground truth (evaluation only: the skills never see
it). The map persists, so a second run on the same store re-opens from memory without
learning.

An exploration that stopped short but learned a model and left the part open is closed
along that model right away (JSON ``tidy_close``): an open part stands in the way of the
next objects. The demo's robot is the one served tasks run on (``TaskRobot``): with a
recording (``--rrd``, ``--rerun-connect``, ``--rerun-spawn``) it logs the pulling force and
camera frames, and the tasks log the handles they grasped and the parts they reconstructed;
before exploring an object the demo looks for its handle with the combined detector and
records the candidates and the front used (``tasks.detect_handle``; the exploration still
starts from the map's handle).

Columns: ``explore`` the learning episode; ``in-episode`` its own re-open / close in joint
space while still holding; ``reopen`` and ``close`` the later tasks from the map alone;
``failure`` the first failure mode of any phase.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from knowledge import DEFAULT_STORE, ArticulatedObjectRecord, HandleRecord, SemanticMap
from robot_iface.tasks import (
    TaskConfig,
    TaskResult,
    close,
    detect_handle,
    explore,
    left_open,
    open,
)
from robot_iface.viz import add_rerun_options, recorder_from_args, replay_learning

__all__ = ["register", "run_demo", "write_prior_map"]

#: Simulator kinds -> map kinds (objects and handles).
OBJECT_KIND = {
    "drawer": "drawer",
    "cabinet_door": "cabinet_door",
    "fridge_door": "refrigerator",
    "dishwasher_door": "dishwasher",
    "oven_door": "oven",
}
HANDLE_KIND = {"bar": "bar", "round_bar": "bar", "knob": "knob", "lever": "lever"}
#: Instance IRIs of the demo's kitchens.
BASE_IRI = "https://w3id.org/artimap/data/"


def register(subparsers: Any) -> None:
    """Add the ``demo`` command."""
    p = subparsers.add_parser(
        "demo",
        help="explore a simulated kitchen, then re-open what was learned from the map",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--kitchen", default="kitchen1", metavar="NAME", help="default: kitchen1")
    p.add_argument(
        "--map",
        default=DEFAULT_STORE,
        metavar="STORE",
        help=f"the map: a directory, 'memory:' or a SPARQL endpoint (default {DEFAULT_STORE})",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulator and the skills")
    p.add_argument(
        "--objects", nargs="*", default=None, metavar="NAME", help="only these objects (names)"
    )
    p.add_argument(
        "--parts",
        default=None,
        metavar="DIR",
        help="where reconstructed parts (PLY) go (default: STORE.parts for a directory "
        "store; 'none' turns reconstruction off)",
    )
    add_rerun_options(p)
    p.set_defaults(handler=run_demo)


def object_iri(object_id: str) -> str:
    """The map IRI of a simulated object ``"<kitchen>/<name>"``."""
    return BASE_IRI + object_id


def write_prior_map(smap: SemanticMap, robot: Any) -> list[str]:
    """Write the simulator's prior map (coarse poses with a few cm of error) for every object
    the map does not have yet, in one transaction. Returns every object's IRI."""
    kitchen = BASE_IRI + robot.world.kitchen.name
    known = {rec.iri for rec in smap.list_objects()}
    records: list[Any] = []
    iris = []
    for prior in robot.world.prior_map():
        iri = object_iri(prior.object_id)
        iris.append(iri)
        if iri in known:
            continue
        records.append(
            ArticulatedObjectRecord(
                iri,
                OBJECT_KIND[prior.kind],  # type: ignore[arg-type]
                kitchen,
                prior.X_world_object,
                np.array(prior.size),
                label=prior.object_id.split("/")[-1],
            )
        )
        records.append(
            HandleRecord(
                iri + "/handle",
                iri,
                HANDLE_KIND[prior.handle_kind],  # type: ignore[arg-type]
                prior.X_world_handle,
                prior.specular,
            )
        )
    if records:
        smap.put(*records, robot="prior-map")
    return iris


@dataclass
class _Row:
    object: str
    kind: str
    reachable: bool = True
    from_memory: bool = False
    learned_model: str | None = None
    true_model: str | None = None
    model_correct: bool = False
    size_error_pct: float | None = None
    opening: float | None = None
    range_max: float | None = None
    explore: str = "skipped"
    reopen: str = "skipped"
    close: str = "skipped"
    failure_mode: str | None = None
    seconds: float = 0.0
    relearned: bool = False
    explore_reopen: str = "skipped"
    explore_close: str = "skipped"
    part_points: int | None = None
    tidy_close: str = "skipped"
    phase_seconds: dict[str, float] | None = None
    attempts: int = 0

    def as_json(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _status(result: TaskResult | None) -> str:
    if result is None:
        return "skipped"
    return "succeeded" if result.succeeded else "failed"


def _evaluate(row: _Row, robot: Any, sim_id: str, smap: SemanticMap, iri: str) -> None:
    """Error against ground truth (evaluation only)."""
    gt = robot.world.ground_truth(sim_id)
    row.true_model = gt.joint_type
    rec = smap.current_model(iri)
    if rec is None or rec.range is None:
        return
    row.learned_model = rec.kind
    row.model_correct = rec.kind == gt.joint_type
    row.range_max = rec.range[1]
    p: Any = rec.parameters
    if rec.kind == "revolute" and row.model_correct:
        row.size_error_pct = 100.0 * (float(p.radius) - gt.handle_lever_m) / gt.handle_lever_m
    elif rec.kind == "prismatic" and row.model_correct:
        true_stroke = gt.limits[1] - gt.limits[0]
        row.size_error_pct = 100.0 * (rec.range[1] - rec.range[0] - true_stroke) / true_stroke


def _parts_dir(args: argparse.Namespace) -> Path | None:
    if args.parts is not None:
        return None if args.parts == "none" else Path(args.parts)
    store = str(args.map)
    if store == "memory:" or "://" in store or store.startswith("sparql"):
        return None
    return Path(store + ".parts")


def _first_failure(results: list[TaskResult | None]) -> str | None:
    """The first failure mode among the tasks' outcomes: each phase of an exploration, the
    final attempt of an open or close (an attempt retried to success is no failure)."""
    for r in results:
        if r is None:
            continue
        finals = r.episodes if not r.from_memory else (r.episode,)
        for e in finals:
            if e.outcome == "failed":
                return e.failure_mode
    return None


def _from_map(
    row: _Row,
    smap: SemanticMap,
    robot: Any,
    iri: str,
    *,
    cfg: TaskConfig,
    observe: Any,
    recorder: Any = None,
) -> tuple[TaskResult, TaskResult | None]:
    """Re-open from the map, then close (tried even after a failed re-open: it may have
    left the part partly open)."""
    op = open(smap, robot, iri, config=cfg, on_observation=observe, recorder=recorder)
    row.reopen = _status(op)
    row.relearned = op.relearned
    if op.relearned:
        row.explore = "succeeded" if op.model is not None else "failed"
    if op.part is not None:
        row.part_points = op.part.point_count
    cl: TaskResult | None = None
    if smap.current_model(iri) is not None:
        cl = close(smap, robot, iri, config=cfg, recorder=recorder)
        row.close = _status(cl)
    row.attempts = len(op.episodes) + (len(cl.episodes) if cl is not None else 0)
    return op, cl


def run_demo(args: argparse.Namespace) -> int:
    """The demo's handler."""
    from robot_iface.service import TaskRobot
    from robot_iface.sim import SimConfig, SimRobot

    cfg = TaskConfig(seed=args.seed, parts_dir=_parts_dir(args))
    smap = SemanticMap.open(args.map)
    recorder = recorder_from_args(args, application="artimap-demo")
    try:
        if not smap.initialized():
            smap.init()
        rows: list[_Row] = []
        with SimRobot(SimConfig(kitchen=args.kitchen, seed=args.seed)) as sim:
            # the robot served tasks run on: force and camera frames go to the recording
            robot = TaskRobot(sim, recorder=recorder)
            iris = write_prior_map(smap, sim)
            recorder.set_time(robot.now())
            recorder.log_map(smap)

            def observe(obs: Any) -> None:
                recorder.set_time(obs.stamp_s)
                recorder.log_robot(robot.base_pose(), obs.X_world_gripper)

            names = {iri.rsplit("/", 1)[-1]: iri for iri in iris}
            chosen = args.objects or list(names)
            for name in chosen:
                if name not in names:
                    print(f"artimap demo: no object {name!r} in {args.kitchen}", file=sys.stderr)
                    return 2
            # each object in turn: explored if the map does not know it, then re-opened and
            # closed from the map alone (at once, so a part an exploration leaves open, e.g.
            # a dishwasher door fallen fully open, does not block the way to those before)
            for k, name in enumerate(chosen, 1):
                iri = names[name]
                sim_id = f"{sim.world.kitchen.name}/{name}"
                print(f"[{k}/{len(chosen)}] {name} ...", file=sys.stderr, flush=True)
                t0 = time.monotonic()
                row = _Row(iri, smap.get_object(iri).kind)
                row.phase_seconds = {}
                results: list[TaskResult | None] = []
                if smap.current_model(iri) is not None:
                    row.from_memory = True
                    op, cl = _from_map(
                        row, smap, robot, iri, cfg=cfg, observe=observe, recorder=recorder
                    )
                    row.from_memory = op.from_memory
                    row.reachable = op.reachable
                    results = [op, cl]
                    row.phase_seconds["reopen_close"] = round(time.monotonic() - t0, 1)
                else:
                    if recorder.enabled:
                        # what the handle detector sees of it (recorded; the exploration
                        # starts from the map's handle)
                        detect_handle(smap, robot, iri, recorder=recorder, seed=args.seed)
                    t_start = robot.now()
                    ex = explore(
                        smap, robot, iri, config=cfg, on_observation=observe, recorder=recorder
                    )
                    if recorder.enabled and len(ex.trajectory):
                        replay_learning(recorder, iri, ex.trajectory, t0_s=t_start)
                    row.reachable = ex.reachable
                    row.explore = _status(ex) if ex.reachable else "skipped"
                    opens = [e for e in ex.episodes if e.action == "open"]
                    closes = [e for e in ex.episodes if e.action == "close"]
                    row.explore_reopen = opens[-1].outcome if opens else "skipped"
                    row.explore_close = closes[-1].outcome if closes else "skipped"
                    row.opening = ex.episode.configuration_reached
                    results = [ex]
                    if left_open(smap, iri, config=cfg) is not None:
                        # an exploration that stopped short left the part open, in the way
                        # of the next ones: close it along what it learned
                        tidy = close(smap, robot, iri, config=cfg, recorder=recorder)
                        row.tidy_close = _status(tidy)
                        results.append(tidy)
                    row.phase_seconds["explore"] = round(time.monotonic() - t0, 1)
                    if smap.current_model(iri) is not None:
                        _progress(row)
                        print(f"[{k}/{len(chosen)}] {name} from the map ...", file=sys.stderr)
                        t1 = time.monotonic()
                        op, cl = _from_map(
                            row, smap, robot, iri, cfg=cfg, observe=observe, recorder=recorder
                        )
                        results += [op, cl]
                        row.phase_seconds["reopen_close"] = round(time.monotonic() - t1, 1)
                row.failure_mode = _first_failure(results)
                row.seconds = round(time.monotonic() - t0, 1)
                _evaluate(row, sim, sim_id, smap, iri)
                recorder.set_time(robot.now())
                recorder.log_object(
                    smap.get_object(iri), smap.handles_of(iri), smap.current_model(iri)
                )
                rows.append(row)
                _progress(row)
        if args.json:
            print(json.dumps({"kitchen": args.kitchen, "objects": [r.as_json() for r in rows]}))
        else:
            _print_table(args.kitchen, rows)
    finally:
        recorder.close()
        smap.close()
    return 0


def _progress(row: _Row) -> None:
    print(
        f"    explore {row.explore} ({row.explore_reopen}/{row.explore_close}) "
        f"map {row.reopen}/{row.close} "
        + (f"(left open: closed {row.tidy_close}) " if row.tidy_close != "skipped" else "")
        + f"{row.failure_mode or ''}",
        file=sys.stderr,
        flush=True,
    )


def _print_table(kitchen: str, rows: list[_Row]) -> None:
    head = (
        f"{'object':24} {'kind':12} {'memory':6} {'model':9} {'truth':9} {'range':>7} "
        f"{'err %':>6} {'explore':9} {'in-episode':19} {'reopen':9} {'close':9} "
        f"{'failure':22} {'s':>6}"
    )
    print(f"kitchen {kitchen}")
    print(head)
    print("-" * len(head))
    for r in rows:
        rng = f"{r.range_max:.3f}" if r.range_max is not None else "-"
        err = f"{r.size_error_pct:+.1f}" if r.size_error_pct is not None else "-"
        memory = "relrn" if r.relearned else ("yes" if r.from_memory else "no")
        inep = f"{r.explore_reopen}/{r.explore_close}" if r.explore != "skipped" else "-"
        print(
            f"{r.object.rsplit('/', 1)[-1]:24} {r.kind:12} {memory:6} "
            f"{r.learned_model or '-':9} {r.true_model or '-':9} {rng:>7} {err:>6} "
            f"{r.explore:9} {inep:19} {r.reopen:9} {r.close:9} {r.failure_mode or '-':22} "
            f"{r.seconds:6.1f}"
        )
