"""Import of existing maps (Turtle, N-Triples, RDF/XML/OWL) and the KnowRob 1 mapping.

- A file that uses artimap terms (an artimap export) is merged into the map's default
  graph, SHACL-checked like any write.
- Any other file keeps its original triples in its own named graph
  (``https://w3id.org/artimap/graph/import/<sha256 prefix>``). If it is a KnowRob 1 semantic
  map, its articulated root objects are also mapped into artimap terms in the default graph,
  typed ``am:LegacyResource`` (checked against the loose SHACL profile).
- ``owl:imports`` are never followed (rdflib's parsers do not follow them).
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rdflib import RDF, BNode, Graph, URIRef
from rdflib.term import Node

from articulation import Pose
from articulation.errors import DegenerateDataError, InvalidInputError
from knowledge._rdf import Plan, as_float, plan_record
from knowledge._records import (
    ArticulatedObjectRecord,
    HandleRecord,
    KitchenRecord,
    ModelRecord,
    PrismaticParameters,
    RevoluteParameters,
)
from knowledge.namespaces import ARTIMAP as AM
from knowledge.namespaces import GRAPH, KNOWROB

__all__ = ["FORMATS", "ImportReport", "import_graph_name", "knowrob_plans", "parse_file"]

#: File suffix -> rdflib parser name.
FORMATS = {
    ".ttl": "turtle",
    ".turtle": "turtle",
    ".nt": "nt",
    ".ntriples": "nt",
    ".owl": "xml",
    ".rdf": "xml",
    ".xml": "xml",
}
FORMAT_NAMES = {
    "turtle": "turtle",
    "ttl": "turtle",
    "nt": "nt",
    "ntriples": "nt",
    "xml": "xml",
    "rdfxml": "xml",
    "owl": "xml",
}

#: KnowRob classes of articulated root objects -> artimap kind (cupboards are refined).
KNOWROB_KINDS = {
    KNOWROB.Drawer: "drawer",
    KNOWROB.Cupboard: "cabinet_door",
    KNOWROB.Refrigerator: "refrigerator",
    KNOWROB.Dishwasher: "dishwasher",
    KNOWROB.Oven: "oven",
}
_TIMEPOINT = re.compile(r"timepoint_([0-9]+(?:\.[0-9]*)?)$")


@dataclass(frozen=True, slots=True, eq=False)
class ImportReport:
    """What an import did.

    Attributes
    ----------
    file : the file imported.
    triples : number of triples parsed from it.
    graph : the named graph holding its original triples (``None`` if merged).
    knowrob : whether it was mapped as a KnowRob 1 map.
    objects, handles, models : artimap objects, handles and models it added.
    """

    file: str
    triples: int
    graph: str | None
    knowrob: bool
    objects: int
    handles: int
    models: int


def parse_file(path: Path, fmt: str | None = None) -> Graph:
    """Parse an RDF file (format from ``fmt`` or the suffix); ``owl:imports`` not followed.

    Raises
    ------
    InvalidInputError
        Unknown format, or the file does not parse.
    FileNotFoundError
        The file does not exist.
    """
    if fmt is not None:
        parser = FORMAT_NAMES.get(fmt.lower())
        if parser is None:
            raise InvalidInputError(f"unknown RDF format {fmt!r} (use turtle, nt or xml)")
    else:
        parser = FORMATS.get(path.suffix.lower())
        if parser is None:
            raise InvalidInputError(
                f"cannot tell the RDF format of {path.name} from its suffix "
                f"(known: {', '.join(sorted(FORMATS))})"
            )
    data = path.read_bytes()
    g = Graph()
    try:
        g.parse(data=data, format=parser)
    except Exception as exc:  # rdflib raises many types (SAX, BadSyntax, ValueError)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InvalidInputError(f"cannot parse {path.name} as {parser}: {first}") from exc
    return g


def import_graph_name(data: bytes) -> URIRef:
    """The named graph of an imported file: by content, so re-imports land in the same one."""
    return GRAPH[f"import/{hashlib.sha256(data).hexdigest()[:16]}"]


def uses_artimap_terms(g: Graph) -> bool:
    """Whether ``g`` is an artimap map (some node is typed with an artimap class)."""
    ns = str(AM)
    return any(str(o).startswith(ns) for o in g.objects(None, RDF.type))


# KnowRob 1 --------------------------------------------------------------------------------
def _parts(g: Graph, root: Node) -> set[Node]:
    """``knowrob:properPhysicalParts+`` of ``root``."""
    seen: set[Node] = set()
    todo = [root]
    while todo:
        n = todo.pop()
        for p in g.objects(n, KNOWROB.properPhysicalParts):
            if p not in seen:
                seen.add(p)
                todo.append(p)
    return seen


def _time_of(g: Graph, perception: Node) -> float:
    t = g.value(perception, KNOWROB.startTime)
    if t is None:
        return float("-inf")
    m = _TIMEPOINT.search(str(t))
    if m:
        return float(m.group(1))
    try:
        return as_float(t)
    except Exception:
        return float("-inf")


def _newest_pose(g: Graph, node: Node) -> Pose | None:
    """Pose of the newest ``knowrob:SemanticMapPerception`` acting on ``node``."""
    perceptions = [
        p
        for p in g.subjects(KNOWROB.objectActedOn, node)
        if (p, RDF.type, KNOWROB.SemanticMapPerception) in g
    ]
    if not perceptions:
        return None
    newest = max(perceptions, key=lambda p: (_time_of(g, p), str(p)))
    matrix_node = g.value(newest, KNOWROB.eventOccursAt)
    if matrix_node is None:
        return None
    m = np.eye(4)
    for i in range(4):
        for j in range(4):
            v = g.value(matrix_node, KNOWROB[f"m{i}{j}"])
            if v is None:
                return None
            m[i, j] = as_float(v)
    try:
        return Pose.from_matrix(m)
    except (ValueError, DegenerateDataError):
        return None


def _size(g: Graph, node: Node) -> tuple[float, float, float] | None:
    vals = []
    for p in (KNOWROB.widthOfObject, KNOWROB.heightOfObject, KNOWROB.depthOfObject):
        v = g.value(node, p)
        if v is None:
            return None
        f = as_float(v)
        if not np.isfinite(f) or f <= 0:
            return None
        vals.append(f)
    return vals[0], vals[1], vals[2]


def _vector(g: Graph, node: Node | None) -> np.ndarray | None:  # type: ignore[type-arg]
    if node is None:
        return None
    vals = [g.value(node, KNOWROB[f"vector{a}"]) for a in "XYZ"]
    if any(v is None for v in vals):
        return None
    vec = np.array([as_float(v) for v in vals if v is not None])
    n = float(np.linalg.norm(vec))
    return None if n < 1e-9 else vec / n


def _related_joints(g: Graph, root: Node, parts: set[Node]) -> tuple[list[Node], bool, bool]:
    """(joints, hinged, prismatic) of a root: joint individuals among its parts or linked to
    it (or a part) by hingedTo / prismaticallyConnectedTo / connectedTo-Rigidly, in either
    direction (KnowRob maps disagree on the direction of hingedTo)."""
    members = parts | {root}
    hinged = prismatic = False
    linked: set[Node] = set()
    for pred, kind in (
        (KNOWROB.hingedTo, "h"),
        (KNOWROB.prismaticallyConnectedTo, "p"),
        (KNOWROB["connectedTo-Rigidly"], ""),
    ):
        for s, o in g.subject_objects(pred):
            if s in members or o in members:
                linked.update((s, o))
                if kind == "h":
                    hinged = True
                elif kind == "p":
                    prismatic = True
    joints = []
    for n in sorted(members | linked, key=str):
        if (n, RDF.type, KNOWROB.HingedJoint) in g:
            joints.append(n)
            hinged = True
        elif (n, RDF.type, KNOWROB.PrismaticJoint) in g:
            joints.append(n)
            prismatic = True
    return joints, hinged, prismatic


def knowrob_plans(g: Graph) -> tuple[list[Plan], int, int, int]:
    """Plans mapping a KnowRob 1 map's articulated root objects into artimap terms.

    Returns ``(plans, n_objects, n_handles, n_models)``; no plans if ``g`` has no such roots.
    """
    roots = sorted(
        {r for cls in KNOWROB_KINDS for r in g.subjects(RDF.type, cls)}
        & set(g.subjects(KNOWROB.describedInMap, None)),
        key=str,
    )
    plans: list[Plan] = []
    kitchens: set[Node] = set()
    n_obj = n_handle = n_model = 0
    for root in roots:
        kind = next(KNOWROB_KINDS[c] for c in KNOWROB_KINDS if (root, RDF.type, c) in g)
        parts = _parts(g, root)
        joints, hinged, prismatic = _related_joints(g, root, parts)
        if kind == "cabinet_door" and prismatic and not hinged:
            kind = "drawer"
        kitchen = g.value(root, KNOWROB.describedInMap)
        if kitchen is not None and kitchen not in kitchens:
            kitchens.add(kitchen)
            plans.append(plan_record(KitchenRecord(str(kitchen), str(kitchen).rsplit("#", 1)[-1])))
        # the front (a knowrob:Door part) carries the front's pose; else the root's own
        fronts = sorted((p for p in parts if (p, RDF.type, KNOWROB.Door) in g), key=str)
        pose = None
        for n in [*fronts, root]:
            pose = _newest_pose(g, n)
            if pose is not None:
                break
        size = _size(g, root)
        plans.append(
            plan_record(
                ArticulatedObjectRecord(
                    str(root),
                    kind,  # type: ignore[arg-type]
                    None if kitchen is None else str(kitchen),
                    pose,
                    None if size is None else np.array(size),
                    label=str(root).rsplit("#", 1)[-1],
                )
            )
        )
        n_obj += 1
        handles = sorted((p for p in parts if (p, RDF.type, KNOWROB.Handle) in g), key=str)
        handle_poses = {}
        for h in handles:
            hp = _newest_pose(g, h)
            handle_poses[h] = hp
            plans.append(plan_record(HandleRecord(str(h), str(root), None, hp)))
            n_handle += 1
        for j in joints:
            is_hinge = (j, RDF.type, KNOWROB.HingedJoint) in g
            lo, hi = g.value(j, KNOWROB.minJointValue), g.value(j, KNOWROB.maxJointValue)
            rng = None if lo is None or hi is None else (as_float(lo), as_float(hi))
            direction = _vector(g, g.value(j, KNOWROB.direction))
            jpose = _newest_pose(g, j)
            first_handle = next((p for p in handle_poses.values() if p is not None), None)
            params: PrismaticParameters | RevoluteParameters | None = None
            if is_hinge and direction is not None and jpose is not None:
                radius_lit = g.value(j, KNOWROB.turnRadius)
                if radius_lit is not None:
                    radius = as_float(radius_lit)
                elif first_handle is not None:
                    offset = first_handle.position - jpose.position
                    radius = float(np.linalg.norm(offset - offset.dot(direction) * direction))
                else:
                    radius = None
                if radius is not None:
                    params = RevoluteParameters(jpose.position, direction, radius)
            elif not is_hinge and direction is not None:
                origin = first_handle or jpose
                if origin is not None:
                    params = PrismaticParameters(origin.position, direction)
            plans.append(
                plan_record(
                    ModelRecord(
                        f"{j}/model",
                        str(root),
                        "revolute" if is_hinge else "prismatic",
                        params,
                        rng,
                        "prior",
                    )
                )
            )
            n_model += 1
    # several joints on one root (a closet with two doors): the first stays current
    current: dict[Node, Plan] = {}
    for p in plans:
        if p.cls == AM.ArticulationModel:
            obj = next(o for s, pr, o in p.triples if pr == AM.modelOf)
            if obj in current:
                p.triples = [t for t in p.triples if t[1] != AM.hasModel]
                p.unique = []
            else:
                current[obj] = p
    for p in plans:
        p.add(p.node, RDF.type, AM.LegacyResource)
    return plans, n_obj, n_handle, n_model


def skolemize(g: Graph, base: str, table: dict[BNode, URIRef] | None = None) -> Graph:
    """A copy of ``g`` with every blank node replaced by a fresh IRI under ``base``."""
    import uuid

    table = {} if table is None else table
    out = Graph()
    for s, p, o in g:
        if isinstance(s, BNode):
            s = table.setdefault(s, URIRef(base + uuid.uuid4().hex))
        if isinstance(o, BNode):
            o = table.setdefault(o, URIRef(base + uuid.uuid4().hex))
        out.add((s, p, o))
    return out


def triples_of_plans(plans: Iterable[Plan]) -> list[tuple[Node, Node, Node]]:
    out: list[tuple[Node, Node, Node]] = []
    for p in plans:
        out.extend(p.triples)
    return out
