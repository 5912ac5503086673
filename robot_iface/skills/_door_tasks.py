"""Room-door attempts written to the map: the episode and what was learned about the door.

The learned facts (lever direction, hinge side, push or pull side, a locked lever seen,
the doorway's width) are properties of the ``am:RoomDoor`` node (terms of
``ontologies/artimap.ttl`` in ``knowledge.namespaces.ARTIMAP``, checked by
``ams:RoomDoorFactsShape``), written by ``write_door_facts`` as one
SHACL-checked SPARQL update whose terms are rdflib nodes (``n3()``: IRIs checked, literals
escaped), and read back with ``door_facts_of``.
"""

from __future__ import annotations

import math
import uuid
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

import numpy as np
from rdflib import XSD, Literal, URIRef

from articulation import FloatArray, Pose
from knowledge import (
    ARTIMAP,
    ArticulatedObjectRecord,
    EpisodeRecord,
    HandleRecord,
    ModelRecord,
    RevoluteParameters,
    SemanticMap,
)
from robot_iface.robot import Robot
from robot_iface.skills._doors import DoorConfig, DoorResult, open_room_door

__all__ = [
    "DoorFacts",
    "door_facts",
    "door_facts_of",
    "record_door_result",
    "traverse_door",
    "write_door_facts",
]

#: The artimap vocabulary (closed: a misspelt room-door term raises AttributeError).
AM = ARTIMAP
_LEVER = {"clockwise": AM.Clockwise, "counter_clockwise": AM.CounterClockwise}
_HINGE = {"left": AM.LeftHinge, "right": AM.RightHinge}
_SIDE = {"push": AM.PushSide, "pull": AM.PullSide}
_FACT_PROPS = (
    AM.leverDirection,
    AM.hingeSide,
    AM.openingSide,
    AM.lockedSeen,
    AM.doorwayWidth,
    AM.doorFactsSeenAt,
)


@dataclass(frozen=True, slots=True, eq=False)
class DoorFacts:
    """What the map knows about a room door (``None``: never learned).

    Attributes
    ----------
    door : the door's IRI.
    lever_direction : ``"clockwise"`` | ``"counter_clockwise"``, seen from the front.
    hinge : ``"left"`` | ``"right"``, seen from the front.
    opens : ``"push"`` | ``"pull"``.
    locked_seen : at the last attempt that reached the lever, whether it was locked.
    doorway_width_m : the leaf's width measured in the depth data, metres.
    seen_at : when these facts were last written (the attempt's start), UTC.
    """

    door: str
    lever_direction: str | None
    hinge: str | None
    opens: str | None
    locked_seen: bool | None
    doorway_width_m: float | None
    seen_at: datetime | None


def _fact_nodes(result: DoorResult, seen_at: datetime) -> dict[URIRef, URIRef | Literal]:
    """The learned facts of one attempt as (property -> RDF node); unknown ones left out."""
    out: dict[URIRef, URIRef | Literal] = {}
    if result.lever_direction is not None:
        out[AM.leverDirection] = _LEVER[result.lever_direction]
    if result.hinge is not None:
        out[AM.hingeSide] = _HINGE[result.hinge]
    if result.opens is not None:
        out[AM.openingSide] = _SIDE[result.opens]
    if result.locked:
        out[AM.lockedSeen] = Literal(True)
    elif result.lever_direction is not None:  # an end of the lever moved: not locked
        out[AM.lockedSeen] = Literal(False)
    if result.doorway_width_m is not None and result.doorway_width_m > 0:
        out[AM.doorwayWidth] = Literal(float(result.doorway_width_m), datatype=XSD.double)
    if out:
        out[AM.doorFactsSeenAt] = Literal(seen_at.astimezone(UTC), datatype=XSD.dateTime)
    return out


def write_door_facts(
    smap: SemanticMap, door: str, result: DoorResult, *, seen_at: datetime, robot_id: str
) -> dict[str, str]:
    """Write the facts an attempt learned onto the door node (one SHACL-checked update).

    Facts the attempt did not learn keep their earlier values. The door must already be in
    the map (``record_door_result`` creates it). Returns the written facts as
    (property IRI -> value text).

    Raises
    ------
    InvalidInputError
        ``door`` is not a valid IRI.
    ShapeViolationError
        The facts violate ``ams:RoomDoorFactsShape`` (the map is unchanged).
    """
    from articulation.errors import InvalidInputError

    facts = _fact_nodes(result, seen_at)
    if not facts:
        return {}
    try:
        d = URIRef(door).n3()  # rdflib refuses to serialise an invalid IRI
    except Exception as exc:
        raise InvalidInputError(f"door must be an IRI (got {door!r}): {exc}") from exc
    delete, insert, where = [], [], []
    for i, (prop, value) in enumerate(facts.items()):
        delete.append(f"{d} {prop.n3()} ?old{i} .")
        insert.append(f"{d} {prop.n3()} {value.n3()} .")
        where.append(f"OPTIONAL {{ {d} {prop.n3()} ?old{i} }}")
    update = (
        f"DELETE {{ {' '.join(delete)} }}\nINSERT {{ {' '.join(insert)} }}\n"
        f"WHERE {{ {' '.join(where)} }}"
    )
    smap.sparql_update(update, robot=robot_id)
    return {str(p): str(v) for p, v in facts.items()}


def door_facts_of(smap: SemanticMap, door: str) -> DoorFacts:
    """The door facts the map holds for ``door`` (SPARQL with the door bound, not formatted)."""
    rows = smap.query(
        """PREFIX am: <https://w3id.org/artimap#>
SELECT ?door ?lever ?hinge ?side ?locked ?width ?at WHERE {
  OPTIONAL { ?door am:leverDirection ?lever }
  OPTIONAL { ?door am:hingeSide ?hinge }
  OPTIONAL { ?door am:openingSide ?side }
  OPTIONAL { ?door am:lockedSeen ?locked }
  OPTIONAL { ?door am:doorwayWidth ?width }
  OPTIONAL { ?door am:doorFactsSeenAt ?at }
}""",
        {"door": URIRef(door)},
    )
    assert isinstance(rows, dict)
    bindings = rows["results"]["bindings"]
    row = bindings[0] if bindings else {}

    def value(key: str) -> str | None:
        cell = row.get(key)
        return None if cell is None else str(cell["value"])

    def back(table: dict[str, URIRef], key: str) -> str | None:
        v = value(key)
        return next((k for k, iri in table.items() if str(iri) == v), None)

    width, locked, at = value("width"), value("locked"), value("at")
    return DoorFacts(
        door=door,
        lever_direction=back(_LEVER, "lever"),
        hinge=back(_HINGE, "hinge"),
        opens=back(_SIDE, "side"),
        locked_seen=None if locked is None else locked in ("true", "1"),
        doorway_width_m=None if width is None else float(width),
        seen_at=None if at is None else datetime.fromisoformat(at),
    )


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
    measured) and the episode, whose note holds the learned facts (``door_facts``); then,
    for a room door, the facts as properties of the door (``write_door_facts``).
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
    if known_kind(smap, door) == "room_door":
        write_door_facts(smap, door, result, seen_at=start, robot_id=robot_id)
    return episode


def known_kind(smap: SemanticMap, door: str) -> str | None:
    """The object kind the map has for ``door``, or None if absent."""
    from articulation.errors import NotFoundError

    try:
        return smap.get_object(door).kind
    except NotFoundError:
        return None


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
        # a pull door is opened, not driven through: the episode says what was done
        action="traverse" if traverse and (result.traversed or result.opens != "pull") else "open",
        kitchen=kitchen,
    )
    return result, episode
