"""Records <-> RDF: which triples a record writes and how a record is read back.

Every record has a main node (its IRI) and owned sub-nodes with IRIs derived from it
(``<iri>/pose``, ``<iri>/range``, ``<iri>/origin``, ...). Replacing a record deletes the main
node's record predicates and all triples of its sub-nodes, then inserts the new ones.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, cast

import numpy as np
from rdflib import RDF, RDFS, XSD, Literal, URIRef
from rdflib.namespace import PROV
from rdflib.term import Node

from articulation import Pose
from articulation.errors import InvalidInputError, StoreError
from knowledge._records import (
    ArticulatedObjectRecord,
    DoorFeaturesRecord,
    EpisodeRecord,
    FitQuality,
    HandleRecord,
    KitchenRecord,
    ModelRecord,
    PartRecord,
    PrismaticParameters,
    Record,
    RevoluteParameters,
    RigidParameters,
)
from knowledge.namespaces import ARTIMAP as AM
from knowledge.namespaces import DATA

Triple = tuple[Node, Node, Node]

OBJECT_CLASS: dict[str, URIRef] = {
    "drawer": AM.Drawer,
    "cabinet_door": AM.CabinetDoor,
    "refrigerator": AM.Refrigerator,
    "dishwasher": AM.Dishwasher,
    "oven": AM.Oven,
    "room_door": AM.RoomDoor,
}
HANDLE_CLASS: dict[str, URIRef] = {
    "bar": AM.BarHandle,
    "knob": AM.KnobHandle,
    "lever": AM.LeverHandle,
}
MODEL_CLASS: dict[str, URIRef] = {
    "rigid": AM.RigidModel,
    "prismatic": AM.PrismaticModel,
    "revolute": AM.RevoluteModel,
}
SOURCE: dict[str, URIRef] = {"learned": AM.Learned, "prior": AM.Prior, "taught": AM.Taught}
ACTION: dict[str, URIRef] = {
    "explore": AM.Explore,
    "open": AM.Open,
    "close": AM.Close,
    "teach": AM.Teach,
    "traverse": AM.Traverse,
    "clean": AM.Clean,
}
OUTCOME: dict[str, URIRef] = {
    "succeeded": AM.Succeeded,
    "failed": AM.Failed,
    "cancelled": AM.Cancelled,
}
FAILURE: dict[str, URIRef] = {
    "handle_not_found": AM.HandleNotFound,
    "grasp_failed": AM.GraspFailed,
    "slipped_at_start": AM.SlippedAtStart,
    "slipped_during_motion": AM.SlippedDuringMotion,
    "too_heavy_at_start": AM.TooHeavyAtStart,
    "too_heavy_during_motion": AM.TooHeavyDuringMotion,
    "locked": AM.Locked,
    "blocked": AM.Blocked,
    "workspace_limit": AM.WorkspaceLimit,
    "ik_failure": AM.IKFailure,
    "timeout": AM.Timeout,
    "not_pushable": AM.NotPushable,
    "contact_lost": AM.ContactLost,
    "robot_fault": AM.RobotFault,
}


def _inverse(d: Mapping[str, URIRef]) -> dict[Node, str]:
    return {v: k for k, v in d.items()}


KIND_OF_OBJECT_CLASS = _inverse(OBJECT_CLASS)
KIND_OF_HANDLE_CLASS = _inverse(HANDLE_CLASS)
KIND_OF_MODEL_CLASS = _inverse(MODEL_CLASS)
SOURCE_NAME = _inverse(SOURCE)
ACTION_NAME = _inverse(ACTION)
OUTCOME_NAME = _inverse(OUTCOME)
FAILURE_NAME = _inverse(FAILURE)

#: Classes whose instances carry ``prov:wasGeneratedBy`` (the latest write that touched them).
TRACKED_CLASSES: frozenset[URIRef] = frozenset(
    {
        AM.Kitchen,
        AM.ArticulatedObject,
        AM.Handle,
        AM.ArticulationModel,
        AM.ReconstructedPart,
        AM.DoorFeatures,
        AM.Episode,
    }
)


def dbl(value: float) -> Literal:
    """An ``xsd:double`` literal whose lexical form round-trips the float exactly."""
    return Literal(repr(float(value)), datatype=XSD.double)


def dt_literal(t: datetime) -> Literal:
    """An ``xsd:dateTime`` literal in UTC."""
    return Literal(t.astimezone(UTC).isoformat(), datatype=XSD.dateTime)


def robot_iri(robot_id: str) -> URIRef:
    """The IRI of the robot agent with id ``robot_id``."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in robot_id)
    return DATA[f"robot/{safe}"]


def agent_iri(name: str) -> URIRef:
    """The IRI of the non-robot agent (importer, CLI, API user) called ``name``."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
    return DATA[f"agent/{safe}"]


def sub(node: URIRef, name: str) -> URIRef:
    """IRI of the owned sub-node ``name`` of ``node``."""
    return URIRef(f"{node}/{name}")


@dataclass
class Plan:
    """The triples one record writes and what a replacement must delete first."""

    node: URIRef
    cls: URIRef
    triples: list[Triple] = field(default_factory=list)
    #: predicates of ``node`` owned by the record (deleted before re-insertion)
    predicates: set[Node] = field(default_factory=set)
    #: owned sub-nodes (all their triples are deleted before re-insertion)
    subnodes: list[URIRef] = field(default_factory=list)
    #: (subject, predicate) pairs whose existing values are replaced (functional links)
    unique: list[tuple[URIRef, URIRef]] = field(default_factory=list)
    #: (predicate, object): existing (?s, predicate, object) links are removed first
    inverse: list[tuple[URIRef, URIRef]] = field(default_factory=list)
    #: nodes the written triples point at whose rdf:type must be known for validation
    context: set[Node] = field(default_factory=set)

    def add(self, s: Node, p: Node, o: Node) -> None:
        self.triples.append((s, p, o))
        if s == self.node:
            self.predicates.add(p)


def _pose_triples(plan: Plan, node: URIRef, pose: Pose, frame: str) -> None:
    plan.subnodes.append(node)
    plan.add(node, RDF.type, AM.Pose)
    plan.add(node, AM.frame, Literal(frame))
    for p, v in zip((AM.x, AM.y, AM.z), pose.position, strict=True):
        plan.add(node, p, dbl(v))
    for p, v in zip((AM.qx, AM.qy, AM.qz, AM.qw), pose.quaternion, strict=True):
        plan.add(node, p, dbl(v))


def _vec_triples(plan: Plan, node: URIRef, cls: URIRef, vec: Any, frame: str | None) -> None:
    plan.subnodes.append(node)
    plan.add(node, RDF.type, cls)
    if frame is not None:
        plan.add(node, AM.frame, Literal(frame))
    for p, v in zip((AM.x, AM.y, AM.z), vec, strict=True):
        plan.add(node, p, dbl(v))


def plan_record(record: Record) -> Plan:
    """The write plan of one record."""
    if isinstance(record, KitchenRecord):
        return _plan_kitchen(record)
    if isinstance(record, ArticulatedObjectRecord):
        return _plan_object(record)
    if isinstance(record, HandleRecord):
        return _plan_handle(record)
    if isinstance(record, ModelRecord):
        return _plan_model(record)
    if isinstance(record, PartRecord):
        return _plan_part(record)
    if isinstance(record, DoorFeaturesRecord):
        return _plan_door_features(record)
    if isinstance(record, EpisodeRecord):
        return _plan_episode(record)
    raise InvalidInputError(f"not a map record: {type(record).__name__}")


def _plan_kitchen(r: KitchenRecord) -> Plan:
    n = URIRef(r.iri)
    plan = Plan(n, AM.Kitchen)
    plan.add(n, RDF.type, AM.Kitchen)
    plan.predicates.add(RDFS.label)
    if r.label is not None:
        plan.add(n, RDFS.label, Literal(r.label))
    return plan


def _plan_object(r: ArticulatedObjectRecord) -> Plan:
    n = URIRef(r.iri)
    plan = Plan(n, AM.ArticulatedObject)
    plan.predicates.update({AM.inKitchen, AM.hasPose, AM.width, AM.height, AM.depth, AM.label})
    plan.subnodes.append(sub(n, "pose"))
    plan.add(n, RDF.type, AM.ArticulatedObject)
    plan.add(n, RDF.type, OBJECT_CLASS[r.kind])
    if r.kitchen is not None:
        plan.add(n, AM.inKitchen, URIRef(r.kitchen))
        plan.context.add(URIRef(r.kitchen))
    if r.pose is not None:
        plan.add(n, AM.hasPose, sub(n, "pose"))
        _pose_triples(plan, sub(n, "pose"), r.pose, r.frame)
    if r.size is not None:
        for p, v in zip((AM.width, AM.height, AM.depth), r.size, strict=True):
            plan.add(n, p, dbl(v))
    if r.label is not None:
        plan.add(n, AM.label, Literal(r.label))
    return plan


def _plan_handle(r: HandleRecord) -> Plan:
    n = URIRef(r.iri)
    obj = URIRef(r.object)
    plan = Plan(n, AM.Handle)
    plan.predicates.update({AM.hasPose, AM.specular, AM.handleLength})
    plan.subnodes.append(sub(n, "pose"))
    plan.add(n, RDF.type, AM.Handle)
    if r.kind is not None:
        plan.add(n, RDF.type, HANDLE_CLASS[r.kind])
    if r.pose is not None:
        plan.add(n, AM.hasPose, sub(n, "pose"))
        _pose_triples(plan, sub(n, "pose"), r.pose, r.frame)
    if r.specular is not None:
        plan.add(n, AM.specular, Literal(r.specular))
    if r.length is not None:
        plan.add(n, AM.handleLength, dbl(r.length))
    plan.inverse.append((AM.hasHandle, n))
    plan.add(obj, AM.hasHandle, n)
    plan.context.add(obj)
    return plan


def _plan_model(r: ModelRecord) -> Plan:
    n = URIRef(r.iri)
    obj = URIRef(r.object)
    plan = Plan(n, AM.ArticulationModel)
    plan.predicates.update(
        {
            AM.modelOf,
            AM.modelSource,
            AM.hasConfigurationRange,
            AM.origin,
            AM.direction,
            AM.axisPoint,
            AM.axisDirection,
            AM.radius,
            AM.graspRotationOffset,
            AM.graspOrientation,
            AM.referenceDirection,
            AM.rigidPose,
            AM.posterior,
            AM.inlierRatio,
            AM.numberOfPoses,
        }
    )
    for name in ("range", "origin", "direction", "axis-point", "axis-direction"):
        plan.subnodes.append(sub(n, name))
    plan.subnodes.extend(
        [
            sub(n, "grasp-rotation"),
            sub(n, "rigid-pose"),
            sub(n, "grasp-orientation"),
            sub(n, "reference-direction"),
        ]
    )
    plan.add(n, RDF.type, AM.ArticulationModel)
    plan.add(n, RDF.type, MODEL_CLASS[r.kind])
    plan.add(n, AM.modelOf, obj)
    plan.add(n, AM.modelSource, SOURCE[r.source])
    p = r.parameters
    if isinstance(p, PrismaticParameters):
        plan.add(n, AM.origin, sub(n, "origin"))
        _vec_triples(plan, sub(n, "origin"), AM.Point, p.origin, r.frame)
        plan.add(n, AM.direction, sub(n, "direction"))
        _vec_triples(plan, sub(n, "direction"), AM.Vector, p.direction, r.frame)
        plan.add(n, AM.graspOrientation, sub(n, "grasp-orientation"))
        _pose_triples(plan, sub(n, "grasp-orientation"), Pose(np.zeros(3), p.rotation), r.frame)
    elif isinstance(p, RevoluteParameters):
        plan.add(n, AM.axisPoint, sub(n, "axis-point"))
        _vec_triples(plan, sub(n, "axis-point"), AM.Point, p.axis_point, r.frame)
        plan.add(n, AM.axisDirection, sub(n, "axis-direction"))
        _vec_triples(plan, sub(n, "axis-direction"), AM.Vector, p.axis_direction, r.frame)
        plan.add(n, AM.radius, dbl(p.radius))
        plan.add(n, AM.graspRotationOffset, sub(n, "grasp-rotation"))
        _pose_triples(plan, sub(n, "grasp-rotation"), Pose(np.zeros(3), p.grasp_rotation), "radial")
        if p.reference_direction is not None:
            plan.add(n, AM.referenceDirection, sub(n, "reference-direction"))
            _vec_triples(
                plan, sub(n, "reference-direction"), AM.Vector, p.reference_direction, r.frame
            )
    elif isinstance(p, RigidParameters):
        plan.add(n, AM.rigidPose, sub(n, "rigid-pose"))
        _pose_triples(plan, sub(n, "rigid-pose"), p.pose, r.frame)
    if r.range is not None:
        rn = sub(n, "range")
        plan.add(n, AM.hasConfigurationRange, rn)
        plan.add(rn, RDF.type, AM.ConfigurationRange)
        plan.add(rn, AM.configurationMin, dbl(r.range[0]))
        plan.add(rn, AM.configurationMax, dbl(r.range[1]))
    q = r.quality
    if q is not None:
        if q.posterior is not None:
            plan.add(n, AM.posterior, dbl(q.posterior))
        if q.inlier_ratio is not None:
            plan.add(n, AM.inlierRatio, dbl(q.inlier_ratio))
        if q.n_poses is not None:
            plan.add(n, AM.numberOfPoses, Literal(int(q.n_poses), datatype=XSD.integer))
    # writing a model makes it the object's current model
    plan.unique.append((obj, AM.hasModel))
    plan.add(obj, AM.hasModel, n)
    plan.context.add(obj)
    return plan


def _plan_part(r: PartRecord) -> Plan:
    n = URIRef(r.iri)
    obj = URIRef(r.object)
    plan = Plan(n, AM.ReconstructedPart)
    plan.predicates.update({AM.file, AM.checksum, AM.pointCount, AM.bboxMin, AM.bboxMax})
    plan.add(n, RDF.type, AM.ReconstructedPart)
    plan.add(n, AM.file, Literal(r.file))
    plan.add(n, AM.checksum, Literal(r.checksum))
    plan.add(n, AM.pointCount, Literal(int(r.point_count), datatype=XSD.integer))
    plan.add(n, AM.bboxMin, sub(n, "bbox-min"))
    _vec_triples(plan, sub(n, "bbox-min"), AM.Point, r.bbox_min, "object")
    plan.add(n, AM.bboxMax, sub(n, "bbox-max"))
    _vec_triples(plan, sub(n, "bbox-max"), AM.Point, r.bbox_max, "object")
    # where the part frame was when recorded (optional: older and imported parts lack it)
    plan.predicates.update(
        {AM.partFramePose, AM.partConfiguration, AM.partModel, AM.meshFile, AM.meshChecksum}
    )
    plan.subnodes.append(sub(n, "frame-pose"))
    if r.pose is not None:
        plan.add(n, AM.partFramePose, sub(n, "frame-pose"))
        _pose_triples(plan, sub(n, "frame-pose"), r.pose, r.frame)
    if r.configuration is not None:
        plan.add(n, AM.partConfiguration, dbl(r.configuration))
    if r.model is not None:
        plan.add(n, AM.partModel, URIRef(r.model))
        plan.context.add(URIRef(r.model))
    if r.mesh_file is not None and r.mesh_checksum is not None:
        plan.add(n, AM.meshFile, Literal(r.mesh_file))
        plan.add(n, AM.meshChecksum, Literal(r.mesh_checksum))
    plan.inverse.append((AM.hasPart, n))
    plan.add(obj, AM.hasPart, n)
    plan.context.add(obj)
    return plan


def door_features_iri(obj: str) -> URIRef:
    """IRI of the door-features node of object ``obj``."""
    return sub(URIRef(obj), "door-features")


def _plan_door_features(r: DoorFeaturesRecord) -> Plan:
    obj = URIRef(r.object)
    n = door_features_iri(r.object)
    plan = Plan(n, AM.DoorFeatures)
    plan.add(n, RDF.type, AM.DoorFeatures)
    for p, v in (
        (AM.doorHeight, r.door_height),
        (AM.doorWidth, r.door_width),
        (AM.centreHeight, r.centre_height),
        (AM.handleOffsetY, r.handle_offset_y),
        (AM.handleOffsetZ, r.handle_offset_z),
    ):
        plan.add(n, p, dbl(v))
    for side in r.hidden_sides:
        plan.add(n, AM.hiddenSide, Literal(side))
    plan.unique.append((obj, AM.hasDoorFeatures))
    plan.add(obj, AM.hasDoorFeatures, n)
    plan.context.add(obj)
    return plan


def _plan_episode(r: EpisodeRecord) -> Plan:
    n = URIRef(r.iri)
    plan = Plan(n, AM.Episode)
    plan.predicates.update(
        {
            AM.actedOn,
            AM.action,
            AM.robot,
            AM.startTime,
            AM.endTime,
            AM.outcome,
            AM.failureMode,
            AM.configurationReached,
            AM.usedModel,
            AM.note,
        }
    )
    robot = robot_iri(r.robot)
    plan.add(n, RDF.type, AM.Episode)
    plan.add(n, AM.actedOn, URIRef(r.object))
    plan.add(n, AM.action, ACTION[r.action])
    plan.add(n, AM.robot, robot)
    plan.add(robot, RDF.type, AM.Robot)
    plan.add(robot, AM.robotId, Literal(r.robot))
    plan.add(n, AM.startTime, dt_literal(r.start))
    plan.add(n, AM.endTime, dt_literal(r.end))
    plan.add(n, AM.outcome, OUTCOME[r.outcome])
    if r.failure_mode is not None:
        plan.add(n, AM.failureMode, FAILURE[r.failure_mode])
    if r.configuration_reached is not None:
        plan.add(n, AM.configurationReached, dbl(r.configuration_reached))
    if r.model is not None:
        plan.add(n, AM.usedModel, URIRef(r.model))
        plan.context.add(URIRef(r.model))
    if r.note is not None:
        plan.add(n, AM.note, Literal(r.note))
    plan.context.add(URIRef(r.object))
    return plan


# reading ----------------------------------------------------------------------------------
class Props:
    """The triples of one node, by predicate."""

    def __init__(self, node: Node, triples: Iterable[Triple]) -> None:
        self.node = node
        self.values: dict[Node, list[Node]] = {}
        for s, p, o in triples:
            if s == node:
                self.values.setdefault(p, []).append(o)

    def __bool__(self) -> bool:
        return bool(self.values)

    def all(self, p: Node) -> list[Node]:
        return self.values.get(p, [])

    def one(self, p: Node) -> Node | None:
        vals = self.values.get(p)
        return vals[0] if vals else None

    def float(self, p: Node) -> float | None:
        v = self.one(p)
        return None if v is None else as_float(v)

    def types(self) -> set[Node]:
        return set(self.all(RDF.type))


def as_float(v: Node) -> float:
    """The float value of a numeric literal (xsd:double, xsd:float, xsd:decimal, ...)."""
    try:
        return float(str(v))
    except ValueError as exc:
        raise StoreError(f"expected a number in the map, found {v!r}") from exc


def read_pose(p: Props) -> tuple[Pose, str] | None:
    """(pose, frame) from a pose node's properties, or None if incomplete."""
    vals = [p.float(k) for k in (AM.x, AM.y, AM.z, AM.qx, AM.qy, AM.qz, AM.qw)]
    if any(v is None for v in vals):
        return None
    fvals = cast(list[float], vals)
    frame = p.one(AM.frame)
    return Pose(np.array(fvals[:3]), np.array(fvals[3:])), ("map" if frame is None else str(frame))


def read_vec(p: Props) -> np.ndarray[Any, np.dtype[np.float64]] | None:
    vals = [p.float(k) for k in (AM.x, AM.y, AM.z)]
    if any(v is None for v in vals):
        return None
    return np.array(vals, dtype=np.float64)


def kind_of(types: set[Node], table: Mapping[Node, str]) -> str | None:
    for t in types:
        if t in table:
            return table[t]
    return None


Fetch = Any  # callable: list of nodes -> list of triples


def read_object(node: URIRef, props: Props, fetch: Fetch) -> ArticulatedObjectRecord:
    kind = kind_of(props.types(), KIND_OF_OBJECT_CLASS)
    if kind is None:
        raise StoreError(f"object <{node}> in the map has no known kind")
    pose: Pose | None = None
    frame = "map"
    pose_node = props.one(AM.hasPose)
    if pose_node is not None:
        got = read_pose(Props(pose_node, fetch([pose_node])))
        if got is not None:
            pose, frame = got
    size_vals = [props.float(p) for p in (AM.width, AM.height, AM.depth)]
    size = None if any(v is None for v in size_vals) else np.array(size_vals)
    kitchen = props.one(AM.inKitchen)
    label = props.one(AM.label)
    return ArticulatedObjectRecord(
        iri=str(node),
        kind=cast(Any, kind),
        kitchen=None if kitchen is None else str(kitchen),
        pose=pose,
        size=size,
        frame=frame,
        label=None if label is None else str(label),
    )


def read_handle(node: URIRef, obj: Node, props: Props, fetch: Fetch) -> HandleRecord:
    pose: Pose | None = None
    frame = "map"
    pose_node = props.one(AM.hasPose)
    if pose_node is not None:
        got = read_pose(Props(pose_node, fetch([pose_node])))
        if got is not None:
            pose, frame = got
    spec = props.one(AM.specular)
    return HandleRecord(
        iri=str(node),
        object=str(obj),
        kind=cast(Any, kind_of(props.types(), KIND_OF_HANDLE_CLASS)),
        pose=pose,
        specular=None if spec is None else str(spec).lower() in ("true", "1"),
        length=props.float(AM.handleLength),
        frame=frame,
    )


def read_model(node: URIRef, props: Props, fetch: Fetch) -> ModelRecord:
    kind = kind_of(props.types(), KIND_OF_MODEL_CLASS)
    if kind is None:
        raise StoreError(f"model <{node}> in the map has no known kind")
    links = [
        props.one(p)
        for p in (
            AM.hasConfigurationRange,
            AM.origin,
            AM.direction,
            AM.axisPoint,
            AM.axisDirection,
            AM.graspRotationOffset,
            AM.rigidPose,
            AM.graspOrientation,
            AM.referenceDirection,
        )
    ]
    triples = fetch([n for n in links if n is not None])
    rng_n, origin_n, dir_n, ap_n, ad_n, gr_n, rp_n, go_n, rd_n = (
        None if n is None else Props(n, triples) for n in links
    )
    frame = "map"
    params: RigidParameters | PrismaticParameters | RevoluteParameters | None = None
    if kind == "prismatic" and origin_n is not None and dir_n is not None:
        o, d = read_vec(origin_n), read_vec(dir_n)
        if o is not None and d is not None:
            rot = np.array([0.0, 0.0, 0.0, 1.0])
            if go_n is not None:
                got = read_pose(go_n)
                if got is not None:
                    rot = np.array(got[0].quaternion)
            params = PrismaticParameters(o, d, rot)
            f = origin_n.one(AM.frame)
            frame = frame if f is None else str(f)
    elif kind == "revolute" and ap_n is not None and ad_n is not None:
        a, d = read_vec(ap_n), read_vec(ad_n)
        radius = props.float(AM.radius)
        if a is not None and d is not None and radius is not None:
            rot = np.array([0.0, 0.0, 0.0, 1.0])
            if gr_n is not None:
                got = read_pose(gr_n)
                if got is not None:
                    rot = np.array(got[0].quaternion)
            ref = None if rd_n is None else read_vec(rd_n)
            params = RevoluteParameters(a, d, radius, rot, ref)
            f = ap_n.one(AM.frame)
            frame = frame if f is None else str(f)
    elif kind == "rigid" and rp_n is not None:
        got = read_pose(rp_n)
        if got is not None:
            params = RigidParameters(got[0])
            frame = got[1]
    rng: tuple[float, float] | None = None
    if rng_n is not None:
        lo, hi = rng_n.float(AM.configurationMin), rng_n.float(AM.configurationMax)
        if lo is not None and hi is not None:
            rng = (lo, hi)
    source = SOURCE_NAME.get(cast(Node, props.one(AM.modelSource)), "prior")
    n_poses = props.one(AM.numberOfPoses)
    quality = None
    if any(props.one(p) is not None for p in (AM.posterior, AM.inlierRatio, AM.numberOfPoses)):
        quality = FitQuality(
            posterior=props.float(AM.posterior),
            inlier_ratio=props.float(AM.inlierRatio),
            n_poses=None if n_poses is None else int(str(n_poses)),
        )
    obj = props.one(AM.modelOf)
    return ModelRecord(
        iri=str(node),
        object="" if obj is None else str(obj),
        kind=cast(Any, kind),
        parameters=params,
        range=rng,
        source=cast(Any, source),
        quality=quality,
        frame=frame,
    )


def read_part(node: URIRef, obj: Node, props: Props, fetch: Fetch) -> PartRecord:
    lo_n, hi_n = props.one(AM.bboxMin), props.one(AM.bboxMax)
    pose_n = props.one(AM.partFramePose)
    triples = fetch([n for n in (lo_n, hi_n, pose_n) if n is not None])
    lo = None if lo_n is None else read_vec(Props(lo_n, triples))
    hi = None if hi_n is None else read_vec(Props(hi_n, triples))
    pose = None if pose_n is None else read_pose(Props(pose_n, triples))
    count = props.one(AM.pointCount)
    model = props.one(AM.partModel)
    mesh, mesh_sum = props.one(AM.meshFile), props.one(AM.meshChecksum)
    q = props.float(AM.partConfiguration) if pose is not None else None
    return PartRecord(
        iri=str(node),
        object=str(obj),
        file=str(props.one(AM.file) or ""),
        checksum=str(props.one(AM.checksum) or ""),
        point_count=0 if count is None else int(str(count)),
        bbox_min=np.zeros(3) if lo is None else lo,
        bbox_max=np.zeros(3) if hi is None else hi,
        pose=None if pose is None else pose[0],
        configuration=q,
        model=None if model is None or q is None else str(model),
        mesh_file=None if mesh is None or mesh_sum is None else str(mesh),
        mesh_checksum=None if mesh is None or mesh_sum is None else str(mesh_sum),
        frame="map" if pose is None else pose[1],
    )


def read_door_features(obj: Node, props: Props) -> DoorFeaturesRecord:
    vals = [
        props.float(p)
        for p in (AM.doorHeight, AM.doorWidth, AM.centreHeight, AM.handleOffsetY, AM.handleOffsetZ)
    ]
    if any(v is None for v in vals):
        raise StoreError(f"door features of <{obj}> are incomplete in the map")
    f = cast(list[float], vals)
    hidden = tuple(str(v) for v in props.all(AM.hiddenSide))
    return DoorFeaturesRecord(str(obj), f[0], f[1], f[2], f[3], f[4], hidden_sides=hidden)


def parse_datetime(v: Node) -> datetime:
    t = datetime.fromisoformat(str(v))
    return t if t.tzinfo is not None else t.replace(tzinfo=UTC)


def read_episode(node: URIRef, props: Props, robot_id: str | None) -> EpisodeRecord:
    def name(p: URIRef, table: Mapping[Node, str]) -> str | None:
        v = props.one(p)
        return None if v is None else table.get(v)

    robot = props.one(AM.robot)
    model = props.one(AM.usedModel)
    note = props.one(AM.note)
    return EpisodeRecord(
        iri=str(node),
        object=str(props.one(AM.actedOn)),
        action=cast(Any, name(AM.action, ACTION_NAME)),
        robot=robot_id or (str(robot).rsplit("/", 1)[-1] if robot is not None else "unknown"),
        start=parse_datetime(cast(Node, props.one(AM.startTime))),
        end=parse_datetime(cast(Node, props.one(AM.endTime))),
        outcome=cast(Any, name(AM.outcome, OUTCOME_NAME)),
        failure_mode=cast(Any, name(AM.failureMode, FAILURE_NAME)),
        configuration_reached=props.float(AM.configurationReached),
        model=None if model is None else str(model),
        note=None if note is None else str(note),
    )


PROV_GENERATED = PROV.wasGeneratedBy
