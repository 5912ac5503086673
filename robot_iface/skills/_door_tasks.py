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
from typing import Any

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
    "DoorPlan",
    "Doorway",
    "door_facts",
    "door_facts_of",
    "door_plan_from_spec",
    "doorways_of",
    "record_door_result",
    "traverse_door",
    "write_door_facts",
    "write_door_opening",
    "write_door_plan",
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
    facts = _fact_nodes(result, seen_at)
    if not facts:
        return {}
    _set_door_properties(smap, door, facts, robot_id=robot_id)
    return {str(p): str(v) for p, v in facts.items()}


def _set_door_properties(
    smap: SemanticMap, door: str, facts: dict[URIRef, URIRef | Literal], *, robot_id: str
) -> None:
    """Replace (or add) one value of each property on ``door``: one SHACL-checked update."""
    from articulation.errors import InvalidInputError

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
    for a room door, the facts as properties of the door (``write_door_facts``) and the
    leaf's opening as left (``write_door_opening``: 0 when locked, a pulled door's
    ``opening_rad``; a pushed leaf's is not measured).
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
        # the leaf as the attempt left it: a locked door stays shut; a pulled one where the
        # pull (and swing) left it. A pushed leaf's opening is not measured: left unknown.
        opening = 0.0 if result.locked else result.opening_rad
        if opening is not None:
            write_door_opening(
                smap, door, min(max(float(opening), 0.0), _MAX_OPENING_RAD), seen_at=end,
                robot_id=robot_id,
            )  # fmt: skip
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


# the doorway and its wall: a floor plan's room doors, base paths between rooms ------------------
#: Largest opening a room door's leaf may be given, radians.
_MAX_OPENING_RAD = math.pi


@dataclass(frozen=True, slots=True, eq=False)
class DoorPlan:
    """A room door as a floor plan has it: the doorway, the wall it sits in, the leaf's swing.

    Attributes
    ----------
    door : the door's IRI; kitchen : the IRI of the kitchen (floor) it belongs to.
    X_world_doorway : the doorway's centre on the floor, world frame: x out of the front
        (the side it is approached from), y to the right of a person facing the front, z up.
    width_m, height_m : the doorway's clear width and height, metres.
    wall_m, wall_thickness_m : length of the straight wall the doorway sits in (centred on
        it, along y) and its thickness (centred on the door plane), metres.
    hinge : ``left`` | ``right`` seen from the front, or None; opens : ``push`` | ``pull``
        (the leaf swings away from / towards the front), or None.
    """

    door: str
    kitchen: str
    X_world_doorway: Pose
    width_m: float
    height_m: float
    wall_m: float
    wall_thickness_m: float
    hinge: str | None = None
    opens: str | None = None


def door_plan_from_spec(
    spec: Any,
    *,
    base_iri: str = "https://w3id.org/artimap/data/",
    wall_thickness_m: float = 0.1,
) -> DoorPlan:
    """The floor plan of a simulated room door (a ``RoomDoorSpec``: the prior, as
    ``write_prior_map`` is for the cabinets): IRI ``base_iri + door_id``; the simulated
    doors' walls are 0.1 m thick."""
    kitchen = spec.door_id.rsplit("/", 1)[0]
    return DoorPlan(
        door=base_iri + spec.door_id,
        kitchen=base_iri + kitchen,
        X_world_doorway=spec.X_world_door(),
        width_m=float(spec.width_m),
        height_m=float(spec.height_m),
        wall_m=float(spec.wall_m),
        wall_thickness_m=float(wall_thickness_m),
        hinge=spec.hinge,
        opens=spec.opens,
    )


def write_door_plan(
    smap: SemanticMap, plans: list[DoorPlan], *, robot_id: str = "prior-map", seen_at: datetime
) -> list[str]:
    """Write room doors from a floor plan: the door (kind ``room_door``, its pose the doorway's
    centre, size (width, height, wall thickness)) if the map lacks it, then its wall
    (``am:wallLength``, ``am:wallThickness``), ``am:doorwayWidth`` and, when the plan has
    them, ``am:hingeSide`` / ``am:openingSide`` (``am:doorFactsSeenAt`` = ``seen_at``).
    Returns the doors' IRIs.

    Raises
    ------
    InvalidInputError
        A non-positive size, a wall not longer than its doorway, an unknown hinge or side,
        or a door in the map that is not a ``room_door`` (nothing is written).
    """
    from articulation.errors import InvalidInputError

    known = {o.iri: o.kind for o in smap.list_objects()}
    for plan in plans:
        sizes = (plan.width_m, plan.height_m, plan.wall_m, plan.wall_thickness_m)
        if not all(math.isfinite(v) and v > 0 for v in sizes):
            raise InvalidInputError(
                f"{plan.door}: width, height, wall length and thickness must be positive "
                f"(got {sizes})"
            )
        if plan.wall_m <= plan.width_m:
            raise InvalidInputError(
                f"{plan.door}: the wall ({plan.wall_m} m) must be longer than its doorway "
                f"({plan.width_m} m)"
            )
        if plan.hinge not in (None, *_HINGE) or plan.opens not in (None, *_SIDE):
            raise InvalidInputError(
                f"{plan.door}: hinge must be left | right and opens push | pull "
                f"(got {plan.hinge!r}, {plan.opens!r})"
            )
        if known.get(plan.door, "room_door") != "room_door":
            raise InvalidInputError(
                f"{plan.door} is in the map as a {known[plan.door]}, not a room_door"
            )
    records = [
        ArticulatedObjectRecord(
            plan.door,
            "room_door",
            plan.kitchen,
            plan.X_world_doorway,
            np.array([plan.width_m, plan.height_m, plan.wall_thickness_m]),
            label=plan.door.rsplit("/", 1)[-1],
        )
        for plan in plans
        if plan.door not in known
    ]
    if records:
        smap.put(*records, robot=robot_id)
    for plan in plans:
        facts: dict[URIRef, URIRef | Literal] = {
            AM.wallLength: Literal(float(plan.wall_m), datatype=XSD.double),
            AM.wallThickness: Literal(float(plan.wall_thickness_m), datatype=XSD.double),
            AM.doorwayWidth: Literal(float(plan.width_m), datatype=XSD.double),
        }
        if plan.hinge is not None:
            facts[AM.hingeSide] = _HINGE[plan.hinge]
        if plan.opens is not None:
            facts[AM.openingSide] = _SIDE[plan.opens]
        facts[AM.doorFactsSeenAt] = Literal(seen_at.astimezone(UTC), datatype=XSD.dateTime)
        _set_door_properties(smap, plan.door, facts, robot_id=robot_id)
    return [plan.door for plan in plans]


def write_door_opening(
    smap: SemanticMap, door: str, opening_rad: float, *, seen_at: datetime, robot_id: str
) -> None:
    """Record a room door's opening as seen (radians, 0 closed): ``am:doorOpening`` and
    ``am:doorOpeningSeenAt``, one SHACL-checked update.

    Raises
    ------
    InvalidInputError
        ``opening_rad`` not in [0, pi], or ``door`` not a room door in the map.
    """
    from articulation.errors import InvalidInputError

    if not (math.isfinite(opening_rad) and 0.0 <= opening_rad <= _MAX_OPENING_RAD):
        raise InvalidInputError(f"a door's opening must lie in [0, pi] radians (got {opening_rad})")
    if known_kind(smap, door) != "room_door":
        raise InvalidInputError(f"{door} is not a room door in the map")
    _set_door_properties(
        smap,
        door,
        {
            AM.doorOpening: Literal(float(opening_rad), datatype=XSD.double),
            AM.doorOpeningSeenAt: Literal(seen_at.astimezone(UTC), datatype=XSD.dateTime),
        },
        robot_id=robot_id,
    )


@dataclass(frozen=True, slots=True, eq=False)
class Doorway:
    """A room door's doorway and wall as the map has them (what base paths between rooms need).

    Attributes
    ----------
    door : the door's IRI; X_world_doorway : the door's pose in the map (the doorway's
        centre on the floor, x out of the front).
    width_m, wall_m, wall_thickness_m : doorway width, wall length and thickness, metres
        (``am:doorwayWidth``, else the door's size; ``am:wallLength``; ``am:wallThickness``,
        else 0.1 m).
    hinge, opens : the door facts, or None; opening_rad : ``am:doorOpening`` or None (never
        seen); locked_seen : ``am:lockedSeen`` or None.
    """

    door: str
    X_world_doorway: Pose
    width_m: float
    wall_m: float
    wall_thickness_m: float
    hinge: str | None
    opens: str | None
    opening_rad: float | None
    locked_seen: bool | None

    def state(self, min_opening_rad: float) -> str:
        """``locked`` (seen locked), ``open`` (seen open at least ``min_opening_rad``),
        ``closed`` (seen open less) or ``unknown`` (its opening never seen)."""
        if self.locked_seen:
            return "locked"
        if self.opening_rad is None:
            return "unknown"
        return "open" if self.opening_rad >= min_opening_rad else "closed"


def doorways_of(smap: SemanticMap) -> list[Doorway]:
    """The room doors of the map that have a wall (``am:wallLength``), by IRI (one query)."""
    rows = smap.query(
        """PREFIX am: <https://w3id.org/artimap#>
SELECT ?door ?len ?thick ?width ?hinge ?side ?open ?locked WHERE {
  ?door a am:RoomDoor ; am:wallLength ?len .
  OPTIONAL { ?door am:wallThickness ?thick }
  OPTIONAL { ?door am:doorwayWidth ?width }
  OPTIONAL { ?door am:hingeSide ?hinge }
  OPTIONAL { ?door am:openingSide ?side }
  OPTIONAL { ?door am:doorOpening ?open }
  OPTIONAL { ?door am:lockedSeen ?locked }
} ORDER BY ?door"""
    )
    assert isinstance(rows, dict)
    out = []
    for row in rows["results"]["bindings"]:

        def value(key: str, row: dict[str, Any] = row) -> str | None:
            cell = row.get(key)
            return None if cell is None else str(cell["value"])

        def back(table: dict[str, URIRef], key: str) -> str | None:
            v = value(key)
            return next((k for k, iri in table.items() if str(iri) == v), None)

        door = value("door")
        assert door is not None
        rec = smap.get_object(door)
        if rec.pose is None:
            continue
        width = value("width")
        thick = value("thick")
        opening, locked = value("open"), value("locked")
        width_m = float(width) if width is not None else 0.9
        if width is None and rec.size is not None:
            width_m = float(rec.size[0])
        out.append(
            Doorway(
                door=door,
                X_world_doorway=rec.pose,
                width_m=width_m,
                wall_m=float(value("len") or 0.0),
                wall_thickness_m=float(thick) if thick is not None else 0.1,
                hinge=back(_HINGE, "hinge"),
                opens=back(_SIDE, "side"),
                opening_rad=None if opening is None else float(opening),
                locked_seen=None if locked is None else locked in ("true", "1"),
            )
        )
    return out
