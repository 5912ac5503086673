"""Room-door attempts written to the map: the episode and what was learned about the door."""

from __future__ import annotations

import math
import uuid
from datetime import UTC, datetime, timedelta

import numpy as np

from articulation import FloatArray, Pose
from knowledge import (
    ArticulatedObjectRecord,
    EpisodeRecord,
    HandleRecord,
    ModelRecord,
    RevoluteParameters,
    SemanticMap,
)
from robot_iface.robot import Robot
from robot_iface.skills._doors import DoorConfig, DoorResult, open_room_door

__all__ = ["door_facts", "record_door_result", "traverse_door"]


def door_facts(result: DoorResult) -> str:
    """The learned facts as the episode's note: ``key=value`` pairs separated by ``; ``."""
    width = "unknown" if result.doorway_width_m is None else f"{result.doorway_width_m:.3f}"
    pushable = "unknown" if result.pushable is None else str(result.pushable).lower()
    return (
        f"lever_direction={result.lever_direction or 'unknown'}; hinge={result.hinge or 'unknown'}; "
        f"locked={str(result.locked).lower()}; pushable={pushable}; doorway_width_m={width}; "
        f"phase={result.phase}; max_force_n={result.max_force_n:.1f}"
    )


def _hinge_model(result: DoorResult, door: str) -> ModelRecord | None:
    """A revolute prior from the touched handle, hinge side, push side and leaf width."""
    s, X = result.surface, result.X_world_handle
    if s is None or X is None or result.hinge is None or result.doorway_width_m is None:
        return None
    n, t = s.normal, s.tangent
    handle = np.asarray(X.position)
    face = handle - float((handle - s.point) @ n) * n
    # the free edge is ~5-10 cm beyond the lever; the hinge one leaf width further
    side = 1.0 if result.hinge == "right" else -1.0
    edge = face - side * 0.07 * t
    axis_point = edge + side * result.doorway_width_m * t
    push = bool(result.pushable)
    up = (result.hinge == "left") == push
    axis = np.array([0.0, 0.0, 1.0 if up else -1.0])
    radius = float(np.linalg.norm((handle - axis_point)[:2]))
    ref = handle - axis_point
    ref[2] = 0.0
    return ModelRecord(
        f"{door}/model/{uuid.uuid4().hex[:12]}",
        door,
        "revolute",
        RevoluteParameters(
            axis_point=np.array([axis_point[0], axis_point[1], handle[2]]),
            axis_direction=axis,
            radius=radius,
            reference_direction=ref / np.linalg.norm(ref),
        ),
        range=(0.0, math.pi / 2),
        source="prior",
    )


def record_door_result(
    smap: SemanticMap,
    door: str,
    result: DoorResult,
    *,
    robot_id: str,
    start: datetime,
    action: str = "traverse",
    kitchen: str | None = None,
) -> EpisodeRecord:
    """Write one attempt at a room door in one transaction and return its episode.

    Written: the door (kind ``room_door``) if the map lacks it, its lever handle at the pose
    found by touch, a revolute prior for the hinge (when hinge side and leaf width were
    measured) and the episode, whose note holds the learned facts (``door_facts``).
    """
    records: list[object] = []
    known = {o.iri for o in smap.list_objects()}
    # the simulated kitchens' convention: a door "<kitchen IRI>/<name>"
    kitchen = kitchen or door.rsplit("/", 1)[0]
    if door not in known and result.surface is not None:
        s = result.surface
        yaw = math.atan2(s.normal[1], s.normal[0])
        records.append(
            ArticulatedObjectRecord(
                door,
                "room_door",
                kitchen,
                Pose.from_xyz_rpy(s.point, (0.0, 0.0, yaw)),
                np.array([result.doorway_width_m or 0.9, 2.0, 0.04]),
            )
        )
    if result.X_world_handle is not None:
        handles = smap.handles_of(door) if door in known else []
        iri = handles[0].iri if handles else f"{door}/handle"
        X = result.X_world_handle
        n = result.surface.normal if result.surface is not None else np.array([1.0, 0.0, 0.0])
        yaw = math.atan2(n[1], n[0])
        records.append(
            HandleRecord(iri, door, "lever", Pose.from_xyz_rpy(X.position, (0.0, 0.0, yaw)), False)
        )
    model = _hinge_model(result, door)
    if model is not None:
        records.append(model)
    end = start + timedelta(seconds=max(0.0, result.end_s - result.start_s))
    ok = result.failure_mode is None
    episode = EpisodeRecord(
        f"{door}/episode/{uuid.uuid4().hex[:12]}",
        door,
        action,  # type: ignore[arg-type]
        robot_id,
        start,
        end,
        "succeeded" if ok else "failed",
        None if ok else result.failure_mode.value,  # type: ignore[union-attr, arg-type]
        None,
        model.iri if model is not None else None,
        door_facts(result),
    )
    records.append(episode)
    smap.put(*records, robot=robot_id)  # type: ignore[arg-type]
    return episode


def traverse_door(
    smap: SemanticMap,
    robot: Robot,
    door: str,
    *,
    point_world: FloatArray | None = None,
    rng: np.random.Generator,
    config: DoorConfig | None = None,
    traverse: bool = True,
    kitchen: str | None = None,
) -> tuple[DoorResult, EpisodeRecord]:
    """Open a room door from a coarse point (default: its handle in the map), drive through,
    and record the attempt (``record_door_result``)."""
    if point_world is None:
        handle = smap.handle_of(door)
        if handle.pose is None:
            from articulation.errors import NotFoundError

            raise NotFoundError(f"the map has no handle pose for {door}; pass point_world")
        point_world = np.asarray(handle.pose.position)
    start = datetime.now(UTC)
    result = open_room_door(robot, point_world, config=config, rng=rng, traverse=traverse)
    episode = record_door_result(
        smap,
        door,
        result,
        robot_id=robot.robot_id,
        start=start,
        action="traverse" if traverse else "open",
        kitchen=kitchen,
    )
    return result, episode
