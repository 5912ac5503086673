"""A service process for the multi-process tests: a small map and a fake robot.

Run as ``python -m tests.robot_iface.service.fake_server --zenoh tcp/127.0.0.1:PORT
--config FILE``; prints one JSON ready line, serves until stdin closes.

The fake robot's tasks take ``STEP_S`` per progress step (``STEPS`` steps), honour cancel
and write an episode to the map, so events and task statuses are real.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import uuid
from datetime import UTC, datetime
from pathlib import Path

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

STEPS = 5
STEP_S = 0.06
N_OBJECTS = 12


class FakeExecutor:
    def __init__(self, smap: SemanticMap, robot_id: str, step_s: float) -> None:
        self.map = smap
        self.robot_id = robot_id
        self.step_s = step_s

    def resolve(self, request: TaskRequest) -> str:
        return resolve_object(self.map, request)

    def __call__(self, request: TaskRequest, object_iri: str, context: TaskContext) -> TaskOutcome:
        start = datetime.now(UTC)
        for i in range(STEPS):
            if context.cancelled():
                return TaskOutcome(
                    False, object=object_iri, message="stopped safely", cancelled=True
                )
            context.progress((i + 1) / STEPS, f"step {i + 1} of {STEPS}")
            time.sleep(self.step_s)
        failed = object_iri.endswith("drawer11")  # a scripted failure for the tests
        episode = f"https://w3id.org/artimap/data/episode/{uuid.uuid4().hex}"
        self.map.add(
            EpisodeRecord(
                episode,
                object_iri,
                request.action,  # type: ignore[arg-type]
                self.robot_id,
                start,
                datetime.now(UTC),
                "failed" if failed else "succeeded",
                failure_mode="too_heavy_at_start" if failed else None,
            )
        )
        return TaskOutcome(
            not failed,
            object=object_iri,
            episode=episode,
            failure_mode="too_heavy_at_start" if failed else None,
        )


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--zenoh", required=True)
    ap.add_argument("--config", type=Path)
    ap.add_argument("--robot", default="r1")
    ap.add_argument("--step-s", type=float, default=STEP_S)
    args = ap.parse_args()
    smap = SemanticMap.open("memory:")
    fill_map(smap, N_OBJECTS)
    options = ServeOptions(
        map="memory:",
        zenoh_listen=(args.zenoh,),
        http="127.0.0.1:0",
        config=load_config(args.config),
    )
    ticks = [0]

    def state() -> dict[str, object]:
        ticks[0] += 1
        pose = {"position": [0.5, 0.0, 0.9], "quaternion": [0.0, 0.0, 0.0, 1.0]}
        return {
            "base": {"x": 0.01 * ticks[0], "y": 0.0, "yaw": 0.0},
            "gripper": {"width": 0.08, "X_base_gripper": pose, "X_world_gripper": pose},
            "time_robot": 0.1 * ticks[0],
            "tick": ticks[0],
        }

    with Service(options, smap=smap) as service:
        service.add_robot(
            args.robot, executor=FakeExecutor(smap, args.robot, args.step_s), state=state
        )
        print(json.dumps({"ready": True, **service.endpoints}), flush=True)
        sys.stdin.read()  # until the test closes our stdin
    smap.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
