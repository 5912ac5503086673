"""A service process with stub robots: ``python -m tests.fleet.robot_stub ...``.

It serves a map (``--map``, filled with ``--objects`` drawers if empty) like ``artimap
serve`` and any number of robots (``--robot ID``, repeatable) whose tasks take ``--task-s``
seconds of "motion" (checked for cancellation every 20 ms) and end with an episode written
to the map; each robot publishes its state at 10 Hz. A control loop thread runs at 100 Hz
and measures its largest gap between two iterations (the robot must never be starved by
the service's queries). Prints ``{"ready": true, ...}`` once serving; on SIGTERM prints
``{"loop_gap_max_ms", "loop_iterations", "tasks_run"}`` and exits.
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from knowledge import EpisodeRecord, SemanticMap
from robot_iface.service import (
    ServeOptions,
    Service,
    TaskContext,
    TaskOutcome,
    TaskRequest,
    load_config,
    resolve_object,
)
from tests.robot_iface.service.helpers import fill_map


class StubExecutor:
    """Tasks that take ``seconds`` and record an episode."""

    def __init__(self, smap: SemanticMap, robot: str, seconds: float) -> None:
        self.smap = smap
        self.robot = robot
        self.seconds = seconds
        self.runs = 0

    def resolve(self, request: TaskRequest) -> str:
        return resolve_object(self.smap, request)

    def __call__(self, request: TaskRequest, object_iri: str, context: TaskContext) -> TaskOutcome:
        start = datetime.now(UTC)
        t0 = time.monotonic()
        cancelled = False
        while time.monotonic() - t0 < self.seconds:
            if context.cancelled():
                cancelled = True
                break
            context.progress((time.monotonic() - t0) / self.seconds)
            time.sleep(0.02)
        self.runs += 1
        iri = f"https://w3id.org/artimap/data/episode/{self.robot}-{int(time.time() * 1e6)}"
        outcome = "cancelled" if cancelled else "succeeded"
        self.smap.put(
            EpisodeRecord(
                iri, object_iri, request.action, self.robot, start, datetime.now(UTC), outcome
            ),
            robot=self.robot,
        )
        return TaskOutcome(
            not cancelled, object=object_iri, episode=iri, cancelled=cancelled, message=outcome
        )


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--map", default="memory:")
    p.add_argument("--objects", type=int, default=3)
    p.add_argument("--listen", action="append", default=[])
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--mode", default="peer")
    p.add_argument("--http")
    p.add_argument("--config", type=Path)
    p.add_argument("--robot", action="append", default=[])
    p.add_argument("--task-s", type=float, default=2.0)
    args = p.parse_args()
    options = ServeOptions(
        map=args.map,
        zenoh_listen=tuple(args.listen),
        zenoh_connect=tuple(args.connect),
        zenoh_mode=args.mode,
        http=args.http,
        config=load_config(args.config),
    )
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    gap = {"max": 0.0, "n": 0}

    def control_loop() -> None:
        last = time.monotonic()
        while not stop.is_set():
            time.sleep(0.01)
            now = time.monotonic()
            gap["max"] = max(gap["max"], now - last)
            gap["n"] += 1
            last = now

    with Service(options) as service:
        if not service.map.list_objects():
            fill_map(service.map, args.objects)
        executors = []
        for i, robot in enumerate(args.robot):
            ex = StubExecutor(service.map, robot, args.task_s)
            executors.append(ex)

            def state(robot: str = robot, i: int = i) -> dict[str, Any]:
                t = time.time()
                return {
                    "time_robot": t,
                    "base": {"x": 0.1 * i, "y": 0.0, "yaw": 0.0},
                    "arm": {"names": [f"j{k}" for k in range(7)], "position": [0.0] * 7},
                }

            service.add_robot(robot, executor=ex, state=state)
        loop = threading.Thread(target=control_loop, daemon=True)
        loop.start()
        print(json.dumps({"ready": True, **service.endpoints}), flush=True)
        stop.wait()
        loop.join(timeout=5)
        print(
            json.dumps(
                {
                    "loop_gap_max_ms": gap["max"] * 1000,
                    "loop_iterations": gap["n"],
                    "tasks_run": sum(e.runs for e in executors),
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
