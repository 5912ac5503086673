"""``SemanticMap``: the typed API over the map store."""

from __future__ import annotations

import contextlib
import logging
import re
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any, cast

import numpy as np
import numpy.typing as npt
import pyoxigraph as ox
from rdflib import RDF, XSD, BNode, Graph, Literal, URIRef
from rdflib.namespace import PROV
from rdflib.term import Node

from articulation import FloatArray, Pose, readonly
from articulation.errors import (
    InvalidInputError,
    NotFoundError,
    ShapeViolationError,
    StoreError,
)
from knowledge import _queries as Q  # noqa: N812
from knowledge._concurrency import ModelEvidence, model_preference
from knowledge._episode_index import EpisodeIndex
from knowledge._import import (
    ImportReport,
    import_graph_name,
    knowrob_plans,
    parse_file,
    skolemize,
    triples_of_plans,
    uses_artimap_terms,
)
from knowledge._rdf import (
    FAILURE_NAME,
    HANDLE_CLASS,
    KIND_OF_HANDLE_CLASS,
    OBJECT_CLASS,
    TRACKED_CLASSES,
    Plan,
    Props,
    agent_iri,
    as_float,
    dbl,
    door_features_iri,
    dt_literal,
    parse_datetime,
    plan_record,
    read_door_features,
    read_episode,
    read_handle,
    read_model,
    read_object,
    read_part,
    robot_iri,
)
from knowledge._records import (
    ArticulatedObjectRecord,
    DoorFeaturesRecord,
    EpisodeRecord,
    FailureMode,
    HandleRecord,
    KitchenRecord,
    LastFailure,
    ModelRecord,
    NearestObject,
    ObjectKind,
    PartRecord,
    Record,
)
from knowledge._results import QueryResult, evaluate_limited, result_from_json
from knowledge._shacl import ShapeResult, validate_graph, validate_triples
from knowledge._store import (
    DEFAULT_STORE,
    Backend,
    OxigraphBackend,
    Quad,
    check_iri,
    data_update,
    json_to_node,
    open_backend,
    to_turtle,
)
from knowledge.namespaces import ARTIMAP as AM
from knowledge.namespaces import DATA, GRAPH
from ontologies import path_of

__all__ = ["SKOLEM_BASE", "SemanticMap"]

Triple = tuple[Node, Node, Node]

#: A change listener: called with the IRIs of the subjects a committed write changed.
ChangeListener = Callable[[frozenset[str]], None]

_log = logging.getLogger(__name__)

#: How often a write to a shared (remote) store is tried when a concurrent write made it
#: invalid between its read and its commit.
WRITE_ATTEMPTS = 4

#: Blank nodes become IRIs under this base before they reach any store.
SKOLEM_BASE = "https://w3id.org/artimap/.well-known/genid/"

#: The named graph holding the artimap ontology (written by ``init``).
ONTOLOGY_GRAPH = GRAPH["ontology"]

#: Incoming links that the shapes check (``sh:inversePath``) or that own a node.
_OWNER_LINKS = (AM.hasHandle, AM.hasPart, AM.hasDoorFeatures)

#: Links whose targets belong to their subject (removed with it).
_OWNED_LINKS = frozenset(
    {
        AM.hasPose,
        AM.hasHandle,
        AM.hasPart,
        AM.hasDoorFeatures,
        AM.hasConfigurationRange,
        AM.origin,
        AM.direction,
        AM.axisPoint,
        AM.axisDirection,
        AM.graspRotationOffset,
        AM.graspOrientation,
        AM.referenceDirection,
        AM.rigidPose,
        AM.bboxMin,
        AM.bboxMax,
    }
)


def _now() -> datetime:
    return datetime.now(UTC)


def _lit_value(term: Mapping[str, str] | None) -> str | None:
    return None if term is None else term["value"]


class _SpatialIndex:
    """Object positions in memory, for nearest-object queries on a single-process store."""

    def __init__(self) -> None:
        self.entries: dict[str, tuple[str, float, float, float]] = {}
        self._arrays: dict[str, tuple[list[str], FloatArray]] | None = None

    def set(self, iri: str, frame: str, xyz: Sequence[float]) -> None:
        self.entries[iri] = (frame, float(xyz[0]), float(xyz[1]), float(xyz[2]))
        self._arrays = None

    def discard(self, iri: str) -> None:
        if self.entries.pop(iri, None) is not None:
            self._arrays = None

    def nearest(self, point: FloatArray, frame: str) -> tuple[str, float] | None:
        if self._arrays is None:
            by_frame: dict[str, tuple[list[str], list[tuple[float, float, float]]]] = {}
            for iri in sorted(self.entries):
                f, x, y, z = self.entries[iri]
                names, rows = by_frame.setdefault(f, ([], []))
                names.append(iri)
                rows.append((x, y, z))
            self._arrays = {
                f: (names, np.array(rows, dtype=np.float64).reshape(-1, 3))
                for f, (names, rows) in by_frame.items()
            }
        got = self._arrays.get(frame)
        if got is None or not got[0]:
            return None
        names, xyz = got
        d2 = np.einsum("ij,ij->i", xyz - point, xyz - point)
        i = int(np.argmin(d2))
        return names[i], float(np.sqrt(d2[i]))


class SemanticMap:
    """The semantic map of one or more kitchens, in a store chosen by a URL-like string.

    Open with ``SemanticMap.open(store)`` (``"./artimap-data"``, ``"memory:"`` or
    ``"sparql+http://HOST:PORT/query"``); use as a context manager. Records go in and come
    out as frozen dataclasses (``knowledge.ArticulatedObjectRecord``, ...). Every write is
    one transaction, SHACL-validated before it commits: a rejected write raises
    ``ShapeViolationError`` and leaves the map unchanged. Every write records its
    provenance: a ``am:MapWrite`` activity with its agent (robot or importer) and time.

    Parameters
    ----------
    backend : an opened store (see ``knowledge._store``).
    agent : id of the agent of writes that name no robot, e.g. ``"artimap-cli"``.
    """

    def __init__(self, backend: Backend, *, agent: str = "artimap") -> None:
        self._backend = backend
        self._agent = agent
        self._index: _SpatialIndex | None = None
        self._index_loaded = False
        # writes read, validate, then apply: one at a time per process
        self._lock = threading.RLock()
        self._listeners: list[ChangeListener] = []
        self._replicas: list[Callable[[str], None]] = []
        self._episode_idx: EpisodeIndex | None = None

    # lifecycle ------------------------------------------------------------------------------
    @classmethod
    def open(
        cls,
        store: str = DEFAULT_STORE,
        *,
        create: bool = True,
        read_only: bool = False,
        agent: str = "artimap",
    ) -> SemanticMap:
        """Open (and with ``create=True`` initialise if empty) the map in ``store``.

        Raises
        ------
        NotFoundError
            ``create=False`` and there is no initialised map in ``store``.
        InvalidInputError
            ``store`` is not a known store form.
        StoreError
            The store cannot be opened (e.g. locked by another process).
        """
        backend = open_backend(store, create=create, read_only=read_only)
        smap = cls(backend, agent=agent)
        try:
            if not smap.initialized():
                if not create or read_only:
                    raise NotFoundError(
                        f"no artimap map in {store!r} (create one with `artimap map init --map {store}`)"
                    )
                smap.init()
        except BaseException:
            backend.close()
            raise
        return smap

    @property
    def store(self) -> str:
        """The store this map lives in (URL-like string)."""
        return self._backend.url

    @property
    def oxigraph_store(self) -> ox.Store | None:
        """The in-process ``pyoxigraph.Store`` (embedded and memory maps), else ``None``.

        For adapters that must stream query results (e.g. a SPARQL endpoint with result
        limits). Read from it freely; never write to it directly: writes must go through
        the map so that they are validated and recorded.
        """
        store = getattr(self._backend, "_store", None)
        return store if isinstance(store, ox.Store) else None

    def close(self) -> None:
        """Flush and release the store (the embedded store's lock)."""
        self._backend.close()

    def __enter__(self) -> SemanticMap:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def initialized(self) -> bool:
        """Whether the store holds an artimap map (the ontology graph is present)."""
        return self._backend.ask(
            "ASK { GRAPH <"
            + str(ONTOLOGY_GRAPH)
            + "> { ?o a <http://www.w3.org/2002/07/owl#Ontology> } }"
        )

    def init(self) -> None:
        """Write the artimap ontology into its named graph (idempotent)."""
        onto = Graph().parse(path_of("artimap.ttl"), format="turtle")
        onto = _skolemize_graph(onto)
        self._apply([], [(s, p, o, ONTOLOGY_GRAPH) for s, p, o in onto])

    # writes ---------------------------------------------------------------------------------
    def add(self, *records: Record, robot: str | None = None) -> None:
        """Add new records in one transaction.

        Raises
        ------
        InvalidInputError
            A record's IRI already exists in the map.
        ShapeViolationError
            The result would violate the SHACL shapes; nothing is written.
        """
        self._write(records, mode="add", robot=robot)

    def update(self, *records: Record, robot: str | None = None) -> None:
        """Replace existing records in one transaction (``NotFoundError`` if one is missing)."""
        self._write(records, mode="update", robot=robot)

    def put(self, *records: Record, robot: str | None = None) -> None:
        """Add or replace records in one transaction (the skills' usual write).

        Writing a ``ModelRecord`` makes it the object's current model (``am:hasModel``);
        earlier models stay in the map (``am:modelOf``) as history.
        """
        self._write(records, mode="put", robot=robot)

    def _write(self, records: Sequence[Record], *, mode: str, robot: str | None) -> None:
        # on a shared (remote) store another process may change what this write read
        # between the read and the commit (e.g. two robots replacing one model at once);
        # the write is then rejected before anything is applied and runs again on a fresh
        # read (optimistic concurrency). A write that is invalid in itself fails every time.
        attempts = WRITE_ATTEMPTS if self._backend.remote else 1
        with self._lock:
            for attempt in range(attempts):
                try:
                    self._write_unlocked(records, mode=mode, robot=robot)
                    return
                except ShapeViolationError:
                    if attempt + 1 >= attempts:
                        raise
                    _log.info("write rejected on a shared store, retrying on a fresh read")
                    time.sleep(0.02 * (attempt + 1))

    def _write_unlocked(self, records: Sequence[Record], *, mode: str, robot: str | None) -> None:
        if not records:
            return
        plans = [plan_record(r) for r in records]
        nodes = [p.node for p in plans]
        if len(set(nodes)) != len(nodes):
            raise InvalidInputError("a write names the same IRI twice")
        lookup: set[Node] = set(nodes)
        for p in plans:
            lookup.update(p.subnodes)
            lookup.update(s for s, _ in p.unique)
            lookup.update(p.context)
        current = self._backend.triples_of(lookup)
        by_subject: dict[Node, list[Triple]] = {}
        for t in current:
            by_subject.setdefault(t[0], []).append(t)
        # kitchens named by objects are created with them
        kitchens_written = {p.node for p in plans if p.cls == AM.Kitchen}
        for r in records:
            if isinstance(r, ArticulatedObjectRecord) and r.kitchen is not None:
                k = URIRef(r.kitchen)
                if k not in kitchens_written and (k, RDF.type, AM.Kitchen) not in set(
                    by_subject.get(k, [])
                ):
                    plans.append(plan_record(KitchenRecord(r.kitchen)))
                    kitchens_written.add(k)
        # several models of one object in one write: the last one becomes current
        last_model: dict[Node, Plan] = {}
        for p in plans:
            if p.cls == AM.ArticulationModel:
                for s, _ in p.unique:
                    last_model[s] = p
        for p in plans:
            if p.cls == AM.ArticulationModel:
                for s, _ in list(p.unique):
                    if last_model[s] is not p:
                        p.triples = [t for t in p.triples if t[1] != AM.hasModel]
        contested = self._arbitrate_models(plans, records, by_subject)
        delete: list[Triple] = []
        insert: list[Triple] = []
        for p in plans:
            existing = by_subject.get(p.node, [])
            exists = any(t[1] == RDF.type and t[2] == p.cls for t in existing)
            if mode == "add" and exists:
                raise InvalidInputError(f"<{p.node}> is already in the map (use update or put)")
            if mode == "update" and not exists and p.node not in kitchens_written - set(nodes):
                raise NotFoundError(f"<{p.node}> is not in the map (use add or put)")
            record_types = {p.cls, *OBJECT_CLASS.values(), *HANDLE_CLASS.values()}
            record_types |= {AM.RigidModel, AM.PrismaticModel, AM.RevoluteModel}
            for t in existing:
                if t[1] in p.predicates or (t[1] == RDF.type and t[2] in record_types):
                    delete.append(t)
            for s in p.subnodes:
                delete.extend(by_subject.get(s, []))
            for s, pred in p.unique:
                delete.extend(t for t in by_subject.get(s, []) if t[1] == pred)
            for pred, obj in p.inverse:
                delete.extend(self._backend.triples_to([obj], pred))
            insert.extend(p.triples)
        self._commit(
            [(s, p_, o, None) for s, p_, o in delete],
            [(s, p_, o, None) for s, p_, o in insert],
            robot=robot,
        )
        self._settle_models(contested)

    # concurrent learners (see knowledge._concurrency for the rule) ----------------------------
    def _arbitrate_models(
        self, plans: list[Plan], records: Sequence[Record], by_subject: dict[Node, list[Triple]]
    ) -> set[Node]:
        """Apply the current-model rule to the models of a write; return the objects whose
        current model the write sets (checked again after the commit)."""
        learned: dict[str, list[EpisodeRecord]] = {}
        models: dict[str, ModelRecord] = {}
        for r in records:
            if isinstance(r, EpisodeRecord) and r.model is not None:
                learned.setdefault(r.model, []).append(r)
            elif isinstance(r, ModelRecord):
                models[r.iri] = r
        objects: set[Node] = set()
        for p in plans:
            if p.cls != AM.ArticulationModel:
                continue
            for obj, pred in list(p.unique):
                if pred != AM.hasModel or not any(t[1] == AM.hasModel for t in p.triples):
                    continue
                objects.add(obj)
                episodes = learned.get(str(p.node))
                current = [
                    t[2] for t in by_subject.get(obj, []) if t[1] == AM.hasModel and t[2] != p.node
                ]
                if not episodes or not current or str(p.node) not in models:
                    continue
                started = min(e.start for e in episodes)
                written = self._written_at(current[0])
                if written is None or written <= started:
                    continue  # the writer could see the current model: a plain replacement
                rec = models[str(p.node)]
                q = rec.quality
                mine = ModelEvidence(
                    rec.iri,
                    rec.source,
                    None if q is None else q.n_poses,
                    None if q is None else q.inlier_ratio,
                    None if q is None else q.posterior,
                    max(e.end for e in episodes),
                )
                theirs = self._evidence(current[0])
                if model_preference(mine, theirs) is theirs:
                    _log.info(
                        "model %s learned concurrently with the current %s of %s: the current "
                        "one has the better evidence and stays current",
                        rec.iri,
                        theirs.iri,
                        obj,
                    )
                    p.unique.remove((obj, pred))
                    p.triples = [t for t in p.triples if not (t[0] == obj and t[1] == pred)]
                    objects.discard(obj)
        return objects

    def _written_at(self, node: Node) -> datetime | None:
        """When the last write that produced ``node`` committed (its provenance)."""
        acts = [t[2] for t in self._backend.triples_of([node]) if t[1] == PROV.wasGeneratedBy]
        times = []
        for t in self._backend.triples_of(acts) if acts else []:
            if t[1] == PROV.endedAtTime:
                with contextlib.suppress(TypeError, ValueError):
                    times.append(parse_datetime(t[2]))
        return max(times) if times else None

    def _evidence(self, model: Node) -> ModelEvidence:
        """What the rule compares of a stored model."""
        props = self._props(model)
        source = props.one(AM.modelSource)
        n = props.one(AM.numberOfPoses)
        ratio = props.one(AM.inlierRatio)
        post = props.one(AM.posterior)
        ends = []
        users = [t[0] for t in self._backend.triples_to([model], AM.usedModel)]
        for t in self._backend.triples_of(users) if users else []:
            if t[1] == AM.endTime:
                with contextlib.suppress(TypeError, ValueError):
                    ends.append(parse_datetime(t[2]))
        names = {AM.Learned: "learned", AM.Prior: "prior", AM.Taught: "taught"}

        def num(v: Node | None) -> float | None:
            try:
                return None if v is None else float(str(v))
            except ValueError:
                return None

        n_f = num(n)
        return ModelEvidence(
            str(model),
            names.get(source) if source is not None else None,  # type: ignore[call-overload]
            None if n_f is None else int(n_f),
            num(ratio),
            num(post),
            max(ends) if ends else None,
        )

    def _settle_models(self, objects: set[Node]) -> None:
        """After a commit: an object left with two current models (two processes replaced
        the same model at once on a shared store) keeps the one the rule prefers."""
        for obj in sorted(objects, key=str):
            links = sorted(
                {t[2] for t in self._backend.triples_of([obj]) if t[1] == AM.hasModel}, key=str
            )
            if len(links) < 2:
                continue
            winner = model_preference(*(self._evidence(m) for m in links))
            losers = [m for m in links if str(m) != winner.iri]
            _log.info("%s had %d current models; %s stays current", obj, len(links), winner.iri)
            self._apply([(obj, AM.hasModel, m, None) for m in losers], [])
            self._after_write({obj})
            self._notify({obj})

    def remove(self, *iris: str, robot: str | None = None) -> None:
        """Remove resources and what they own, in one transaction.

        An object takes its pose, handles, models (current and history), parts, door
        features and the episodes that acted on it; a handle its pose and its episodes; a
        model its parameters and range (the object is left without a current model if it
        was current). A kitchen that still holds objects cannot be removed.

        Raises
        ------
        NotFoundError
            An IRI is not in the map.
        InvalidInputError
            A kitchen still holds objects.
        """
        with self._lock:
            self._remove_unlocked(iris, robot=robot)

    def _remove_unlocked(self, iris: Sequence[str], *, robot: str | None) -> None:
        todo: list[Node] = []
        for iri in iris:
            self._check_iri(iri)
            node = URIRef(iri)
            types = self._props(node).types()
            if not types:
                raise NotFoundError(f"<{iri}> is not in the map")
            if AM.Kitchen in types and self._backend.triples_to([node], AM.inKitchen):
                raise InvalidInputError(f"kitchen <{iri}> still holds objects; remove them first")
            todo.append(node)
        doomed: set[Node] = set()
        while todo:
            current = todo.pop()
            if current in doomed:
                continue
            doomed.add(current)
            for _, p, o in self._backend.triples_of([current]):
                if p in _OWNED_LINKS and isinstance(o, URIRef):
                    todo.append(o)
            for pred in (AM.modelOf, AM.actedOn):
                todo.extend(t[0] for t in self._backend.triples_to([current], pred))
        delete = set(self._backend.triples_of(doomed)) | set(self._backend.triples_to(doomed))
        self._commit([(s, p, o, None) for s, p, o in sorted(delete)], [], robot=robot)
        if self._index is not None:
            for gone in doomed:
                self._index.discard(str(gone))

    def _agent_triples(self, robot: str | None, activity: URIRef) -> list[Triple]:
        if robot is not None:
            agent = robot_iri(robot)
            triples: list[Triple] = [
                (agent, RDF.type, AM.Robot),
                (agent, RDF.type, PROV.SoftwareAgent),
                (agent, AM.robotId, Literal(robot)),
            ]
        else:
            agent = agent_iri(self._agent)
            triples = [(agent, RDF.type, AM.Importer), (agent, RDF.type, PROV.SoftwareAgent)]
        triples.append((activity, PROV.wasAssociatedWith, agent))
        return triples

    def _commit(
        self,
        delete: Sequence[Quad],
        insert: Sequence[Quad],
        *,
        robot: str | None,
        activity_class: URIRef = AM.MapWrite,
        activity_extra: Sequence[Triple] = (),
    ) -> None:
        with self._lock:
            self._commit_unlocked(
                delete,
                insert,
                robot=robot,
                activity_class=activity_class,
                activity_extra=activity_extra,
            )

    def _commit_unlocked(
        self,
        delete: Sequence[Quad],
        insert: Sequence[Quad],
        *,
        robot: str | None,
        activity_class: URIRef = AM.MapWrite,
        activity_extra: Sequence[Triple] = (),
    ) -> None:
        """Validate and apply one transaction (delete, then insert); raise if it is invalid."""
        insert = _skolemize_quads(insert)
        d_del = {(s, p, o) for s, p, o, g in delete if g is None}
        d_ins = {(s, p, o) for s, p, o, g in insert if g is None}
        n_del = {q for q in delete if q[3] is not None}
        n_ins = {q for q in insert if q[3] is not None}
        changed = {t[0] for t in d_del | d_ins}
        current = set(self._backend.triples_of(changed))
        both = d_del & d_ins
        d_del = (d_del - both) & current
        d_ins = d_ins - current
        post = (current - d_del) | d_ins
        post_types: dict[Node, set[Node]] = {}
        for s, p, o in post:
            if p == RDF.type:
                post_types.setdefault(s, set()).add(o)
        # provenance: every tracked resource the write touches points to this write
        activity = DATA[f"write/{uuid.uuid4().hex}"]
        post_subjects = _subjects(post)
        tracked = sorted(
            (
                s
                for s in changed
                if post_types.get(s, set()) & TRACKED_CLASSES and s in post_subjects
            ),
            key=str,
        )
        if d_del or d_ins or n_del or n_ins:
            old_gen = {t for t in post if t[1] == PROV.wasGeneratedBy}
            tracked_set = set(tracked)
            old = {t for t in old_gen if t[0] in tracked_set}
            d_del |= old & current
            d_ins -= old
            post -= old
            for s in tracked:
                gen = (s, PROV.wasGeneratedBy, activity)
                d_ins.add(gen)
                post.add(gen)
            prov_triples = [
                (activity, RDF.type, activity_class),
                (activity, RDF.type, AM.MapWrite),
                (activity, RDF.type, PROV.Activity),
                (activity, PROV.endedAtTime, dt_literal(_now())),
                *self._agent_triples(robot, activity),
                *((activity, p, o) for _, p, o in activity_extra),
            ]
            d_ins.update(prov_triples)
            post.update(prov_triples)
        else:
            return
        focus: set[Node] = {t[0] for t in d_del | d_ins}
        # nodes left without triples may leave dangling links behind: check who points at them
        post_subjects = _subjects(post)
        gone = {s for s in changed if s not in post_subjects}
        extra_context: list[Triple] = []
        if gone:
            incoming = self._backend.triples_to(gone)
            referrers = {t[0] for t in incoming} - focus
            if referrers:
                focus |= referrers
                post |= set(self._backend.triples_of(referrers)) - d_del
        # context: types of the nodes the focus points to, owners of handles/parts/features
        focus_triples = [t for t in post if t[0] in focus]
        pointed = {o for _, _, o in focus_triples if isinstance(o, URIRef) and o not in focus}
        extra_context.extend(t for t in self._backend.triples_of(pointed) if t[1] == RDF.type)
        owned = [
            s
            for s in focus
            if post_types.get(s, set()) & {AM.Handle, AM.ReconstructedPart, AM.DoorFeatures}
        ]
        if owned:
            for pred in _OWNER_LINKS:
                for t in self._backend.triples_to(owned, pred):
                    if t not in d_del:
                        extra_context.append(t)
                        if t[0] not in focus:
                            extra_context.extend(
                                u for u in self._backend.triples_of([t[0]]) if u[1] == RDF.type
                            )
        violations = validate_graph(set(focus_triples).union(extra_context), focus)
        if violations:
            raise ShapeViolationError(_violation_message(violations))
        # (store order is irrelevant: no sorting, which costs seconds on bulk writes)
        self._apply(
            [(s, p, o, None) for s, p, o in d_del] + list(n_del),
            [(s, p, o, None) for s, p, o in d_ins] + list(n_ins),
        )
        self._after_write(changed)
        self._notify(changed)

    def _apply(self, delete: Sequence[Quad], insert: Sequence[Quad]) -> None:
        """Apply one write to the store, then hand it to the replicas (commit order)."""
        self._backend.apply(delete, insert)
        if self._replicas and (delete or insert):
            text = data_update(delete, insert)
            for replica in list(self._replicas):
                try:
                    replica(text)
                except Exception:
                    _log.exception("a map replica failed to take a write")

    def replicate(self, replica: Callable[[str], None]) -> tuple[bytes, Callable[[], None]]:
        """Keep a copy of this map elsewhere (another process's store) in step with it.

        Returns the whole store now as N-Quads and, from then on, calls ``replica`` with
        every write as one SPARQL update (``DELETE DATA``/``INSERT DATA`` of ground quads,
        in commit order, in the writing thread, under the write lock): a store loaded with
        the dump that applies these updates in order holds what this map holds. Only for
        embedded and memory maps (``oxigraph_store``).

        Returns
        -------
        (N-Quads of the store, a function that stops the replication)

        Raises
        ------
        InvalidInputError
            A remote map (its store is elsewhere already).
        """
        if not callable(replica):
            raise InvalidInputError(f"a replica must be callable (got {replica!r})")
        store = self.oxigraph_store
        if store is None:
            raise InvalidInputError("only an embedded or memory map can be replicated")
        with self._lock:
            dump = store.dump(format=ox.RdfFormat.N_QUADS)
            self._replicas.append(replica)

        def stop() -> None:
            with self._lock, contextlib.suppress(ValueError):
                self._replicas.remove(replica)

        return bytes(dump or b""), stop

    # change subscription --------------------------------------------------------------------
    def subscribe(self, listener: ChangeListener) -> Callable[[], None]:
        """Call ``listener`` after every write this map commits from now on.

        The listener receives the IRIs of the subjects the write changed (a ``frozenset``
        of strings: records written or removed, their poses, ranges, the write's
        provenance activity). It runs in the writing thread after the write committed,
        while this map's write lock is held, so listeners see writes in commit order and
        should be quick. A listener that raises is logged and never fails the write.
        Writes by other processes to a shared store are not seen.

        Returns
        -------
        A function that unsubscribes the listener (calling it twice is harmless).
        """
        if not callable(listener):
            raise InvalidInputError(f"a change listener must be callable (got {listener!r})")
        with self._lock:
            self._listeners.append(listener)

        def unsubscribe() -> None:
            with self._lock, contextlib.suppress(ValueError):
                self._listeners.remove(listener)

        return unsubscribe

    def _notify(self, changed: set[Node]) -> None:
        if not self._listeners:
            return
        iris = frozenset(str(n) for n in changed if isinstance(n, URIRef))
        for listener in list(self._listeners):
            try:
                listener(iris)
            except Exception:  # a broken listener must never fail a committed write
                _log.exception("map change listener %r failed", listener)

    def _after_write(self, changed: set[Node]) -> None:
        """Keep the in-memory indexes in step with a committed write."""
        if self._episode_idx is not None:
            try:
                self._episode_idx.refresh(changed, self._backend.triples_of(changed))
            except Exception:  # rebuilt from the store on next use
                self._episode_idx = None
        self._refresh_spatial(changed)

    def _refresh_spatial(self, changed: set[Node]) -> None:
        """Keep the spatial index in step: re-read the positions of touched objects."""
        if self._index is None or not self._index_loaded:
            return
        objects = set(changed)
        objects |= {t[0] for t in self._backend.triples_to(changed, AM.hasPose)}
        for obj in objects:
            props = self._props(obj)
            if AM.ArticulatedObject not in props.types():
                self._index.discard(str(obj))
                continue
            pose = props.one(AM.hasPose)
            if pose is None:
                self._index.discard(str(obj))
                continue
            pp = self._props(pose)
            xyz = [pp.float(k) for k in (AM.x, AM.y, AM.z)]
            frame = pp.one(AM.frame)
            if any(v is None for v in xyz) or frame is None:
                self._index.discard(str(obj))
            else:
                self._index.set(str(obj), str(frame), cast(list[float], xyz))

    # raw SPARQL -----------------------------------------------------------------------------
    def query(
        self, sparql: str, bindings: Mapping[str, Any] | None = None
    ) -> dict[str, Any] | Graph:
        """Run a SPARQL 1.1 query on the store's engine.

        Parameters
        ----------
        sparql : a SELECT, ASK, CONSTRUCT or DESCRIBE query; it sees the map (the default
            graph) and, through ``GRAPH``, the named graphs (ontology, imported originals).
        bindings : variable name -> value (str IRIs must be passed as ``rdflib.URIRef``;
            floats, ints, bools and other strings become literals). Bound by the store,
            never formatted into the query text.

        Returns
        -------
        SPARQL 1.1 Query Results JSON (a dict) for SELECT and ASK; an ``rdflib.Graph`` for
        CONSTRUCT and DESCRIBE.

        Raises
        ------
        InvalidInputError
            The query is malformed (the map is unchanged: updates are refused here).
        """
        if bindings:
            nodes = {k: _to_node(v) for k, v in bindings.items()}
            try:
                return self._backend.select(sparql, nodes).as_json()
            except InvalidInputError as exc:
                if "expected a SELECT" not in str(exc):
                    raise
                return {"head": {}, "boolean": self._backend.ask(sparql, nodes)}
        return self._backend.query(sparql)

    def query_limited(
        self,
        sparql: str,
        *,
        timeout_s: float | None = None,
        max_rows: int | None = None,
        cancel: threading.Event | None = None,
        pause: Callable[[], None] | None = None,
    ) -> QueryResult:
        """Run a SPARQL 1.1 query within a time limit and a result-size limit.

        On the embedded and in-memory stores the solutions are streamed from the store's
        engine and evaluation stops at ``timeout_s``, after ``max_rows`` solutions or
        triples, or when ``cancel`` is set, without materialising more than the limit (the
        deadline is checked between solutions: a query that computes long before its first
        solution, e.g. a big ORDER BY, stops only then). On a remote store the endpoint's
        answer is read whole (``RemoteBackend`` has its own HTTP time-out) and then held
        to the same limits. ``pause`` is called between slices of streamed solutions (see
        ``knowledge._results.evaluate_limited``).

        Returns
        -------
        ``knowledge.QueryResult``: rows, a boolean or triples as SPARQL results JSON terms.

        Raises
        ------
        InvalidInputError
            The query is malformed (updates are refused here).
        QueryLimitError
            ``reason`` ``"timeout"``, ``"cancelled"`` or ``"too_many_results"``.
        StoreError
            The store failed.
        """
        if timeout_s is not None and not (timeout_s > 0 and np.isfinite(timeout_s)):
            raise InvalidInputError(f"timeout_s must be a positive number (got {timeout_s})")
        if max_rows is not None and (isinstance(max_rows, bool) or max_rows < 0):
            raise InvalidInputError(f"max_rows must be an int >= 0 (got {max_rows})")
        store = self.oxigraph_store
        if store is not None:
            return evaluate_limited(
                store, sparql, timeout_s=timeout_s, max_rows=max_rows, cancel=cancel, pause=pause
            )
        t0 = time.monotonic()
        result = result_from_json(self.query(sparql), max_rows=max_rows)
        if timeout_s is not None and time.monotonic() - t0 > timeout_s:
            from knowledge._results import QueryLimitError

            raise QueryLimitError(
                "timeout", timeout_s, f"the query ran longer than the limit of {timeout_s:g} s"
            )
        return result

    def sparql_update(self, sparql: str, *, robot: str | None = None) -> None:
        """Run a SPARQL 1.1 Update as one SHACL-checked transaction.

        ``INSERT DATA`` / ``DELETE DATA`` updates are validated on the affected subgraph
        only. A single ``DELETE {...} INSERT {...} WHERE {...}`` (or ``DELETE WHERE``) on
        the default graph is turned into CONSTRUCT queries of its templates over its WHERE
        pattern, run on the store: the triples it would delete and insert are then checked
        like any write, at a cost that follows the size of the change, not of the map.
        Other updates (several operations, ``WITH``, ``USING``, ``GRAPH`` templates,
        ``LOAD``, ``CLEAR``...) are first run on an in-memory copy of the store to learn what
        they change, which costs time in proportion to the map's size. Blank nodes the
        update creates are skolemized.

        Raises
        ------
        InvalidInputError
            The update is malformed.
        ShapeViolationError
            The result would violate the shapes; the map is unchanged.
        """
        scratch = ox.Store()
        try:
            scratch.update(sparql)  # syntax check on an empty store, nothing else
        except SyntaxError as exc:
            raise InvalidInputError(f"malformed SPARQL update: {exc}") from exc
        except OSError as exc:
            raise StoreError(f"update failed: {exc}") from exc
        ground = _ground_data_update(sparql)
        with self._lock:
            plan = None if ground is not None else _modify_as_constructs(sparql)
            effect = None if plan is None else self._effect_of(plan)
            if ground is not None:
                delete, insert = ground
            elif effect is not None:
                delete, insert = effect
            else:
                before = set(self._backend.quads())
                stage = OxigraphBackend(None)
                stage.apply([], list(before))
                stage.update(sparql)
                after = set(stage.quads())
                stage.close()
                delete = sorted(before - after, key=str)
                insert = sorted(after - before, key=str)
            self._commit(delete, insert, robot=robot)
            self._index_loaded = False

    def _effect_of(
        self, plan: tuple[str | None, str | None]
    ) -> tuple[list[Quad], list[Quad]] | None:
        """(delete, insert) of a DELETE/INSERT ... WHERE on the default graph: two CONSTRUCTs
        over its WHERE pattern, run on the store itself (no copy of the map). ``None`` if a
        CONSTRUCT is refused (then the caller stages the update instead)."""
        out: list[list[Quad]] = []
        for q in plan:
            if q is None:
                out.append([])
                continue
            try:
                out.append([(s, p, o, None) for s, p, o in self._backend.construct(q)])
            except InvalidInputError:
                return None
        return out[0], out[1]

    # reads ----------------------------------------------------------------------------------
    def _props(self, node: Node) -> Props:
        return Props(node, self._backend.triples_of([node]))

    def _fetch(self, nodes: Iterable[Node]) -> list[Triple]:
        return self._backend.triples_of(list(nodes))

    def _require(self, iri: str, cls: URIRef, what: str) -> Props:
        props = self._props(URIRef(iri))
        if cls not in props.types():
            raise NotFoundError(f"no {what} <{iri}> in the map")
        return props

    def get_kitchen(self, iri: str) -> KitchenRecord:
        """The kitchen ``iri`` (``NotFoundError`` if absent)."""
        props = self._require(iri, AM.Kitchen, "kitchen")
        label = props.one(URIRef("http://www.w3.org/2000/01/rdf-schema#label"))
        return KitchenRecord(iri, None if label is None else str(label))

    def list_kitchens(self) -> list[KitchenRecord]:
        """All kitchens, sorted by IRI."""
        rows = self._backend.select(
            "SELECT ?k WHERE { ?k a <https://w3id.org/artimap#Kitchen> } ORDER BY ?k"
        ).rows
        return [self.get_kitchen(r["k"]["value"]) for r in rows]

    def get_object(self, iri: str) -> ArticulatedObjectRecord:
        """The articulated object ``iri`` (``NotFoundError`` if absent)."""
        props = self._require(iri, AM.ArticulatedObject, "articulated object")
        return read_object(URIRef(iri), props, self._fetch)

    def list_objects(
        self, *, kind: ObjectKind | None = None, kitchen: str | None = None
    ) -> list[ArticulatedObjectRecord]:
        """Articulated objects (optionally of one kind and/or in one kitchen), by IRI."""
        return [self.get_object(iri) for iri in self.objects_by_kind(kind, kitchen=kitchen)]

    def get_handle(self, iri: str) -> HandleRecord:
        """The handle ``iri`` (``NotFoundError`` if absent)."""
        props = self._require(iri, AM.Handle, "handle")
        owners = self._backend.triples_to([URIRef(iri)], AM.hasHandle)
        owner = owners[0][0] if owners else URIRef("urn:artimap:unknown")
        return read_handle(URIRef(iri), owner, props, self._fetch)

    def handles_of(self, obj: str) -> list[HandleRecord]:
        """All handles of object ``obj``, by IRI (named query ``handle_of``)."""
        self._check_iri(obj)
        res = self._backend.select(Q.HANDLE_OF, {"object": URIRef(obj)})
        out = []
        seen: set[str] = set()
        for row in res.rows:
            h = row["handle"]["value"]
            if h in seen:
                continue
            seen.add(h)
            out.append(_handle_from_row(obj, row))
        return out

    def handle_of(self, obj: str) -> HandleRecord:
        """The handle (pose, kind) of object ``obj``; the first by IRI if it has several.

        Raises
        ------
        NotFoundError
            The object has no handle in the map.
        """
        handles = self.handles_of(obj)
        if not handles:
            raise NotFoundError(f"object <{obj}> has no handle in the map")
        return handles[0]

    def get_model(self, iri: str) -> ModelRecord:
        """The articulation model ``iri`` (``NotFoundError`` if absent)."""
        props = self._require(iri, AM.ArticulationModel, "articulation model")
        return read_model(URIRef(iri), props, self._fetch)

    def current_model(self, obj: str) -> ModelRecord | None:
        """The current model of ``obj`` with its range, or ``None`` if it has none."""
        self._check_iri(obj)
        rows = self._backend.select(Q.CURRENT_MODEL, {"object": URIRef(obj)}).rows
        if not rows:
            return None
        return self.get_model(rows[0]["model"]["value"])

    def models_of(self, obj: str) -> list[ModelRecord]:
        """Every model ever written for ``obj`` (current and history), by IRI."""
        refs = self._backend.triples_to([URIRef(obj)], AM.modelOf)
        return [self.get_model(str(s)) for s in sorted({t[0] for t in refs}, key=str)]

    def parts_of(self, obj: str) -> list[PartRecord]:
        """The reconstructed parts of ``obj``, by IRI."""
        props = self._props(URIRef(obj))
        out = []
        for part in sorted(props.all(AM.hasPart), key=str):
            out.append(read_part(cast(URIRef, part), URIRef(obj), self._props(part), self._fetch))
        return out

    def door_features(self, obj: str) -> DoorFeaturesRecord | None:
        """The door features of ``obj``, or ``None`` if it has none."""
        node = door_features_iri(obj)
        props = self._props(node)
        if not props:
            return None
        return read_door_features(URIRef(obj), props)

    def all_door_features(self) -> list[DoorFeaturesRecord]:
        """Door features of every object that has them (for recall), by object IRI."""
        rows = self._backend.select(
            "SELECT ?o WHERE { ?o <https://w3id.org/artimap#hasDoorFeatures> ?f } ORDER BY ?o"
        ).rows
        out = []
        for r in rows:
            got = self.door_features(r["o"]["value"])
            if got is not None:
                out.append(got)
        return out

    def get_episode(self, iri: str) -> EpisodeRecord:
        """The episode ``iri`` (``NotFoundError`` if absent)."""
        props = self._require(iri, AM.Episode, "episode")
        robot = props.one(AM.robot)
        robot_id = None
        if robot is not None:
            rid = self._props(robot).one(AM.robotId)
            robot_id = None if rid is None else str(rid)
        return read_episode(URIRef(iri), props, robot_id)

    def episodes(self, obj: str | None = None) -> list[EpisodeRecord]:
        """Episodes (of one object or handle, or all), oldest first."""
        if obj is None:
            rows = self._backend.select(
                Q.PREFIX + "SELECT ?e WHERE { ?e a am:Episode ; am:startTime ?t } ORDER BY ?t ?e"
            ).rows
        else:
            self._check_iri(obj)
            rows = self._backend.select(
                Q.PREFIX
                + "SELECT ?e ?object WHERE { #BINDINGS\n ?e am:actedOn ?object ; am:startTime ?t } "
                "ORDER BY ?t ?e",
                {"object": URIRef(obj)},
            ).rows
        return [self.get_episode(r["e"]["value"]) for r in rows]

    # named queries --------------------------------------------------------------------------
    def nearest_object(self, point: npt.ArrayLike, *, frame: str = "map") -> NearestObject | None:
        """The articulated object whose pose is nearest to ``point``.

        Parameters
        ----------
        point : (3,) float64, metres, in ``frame`` (a coarse designation, e.g. a click).
        frame : only objects whose pose is in this frame are considered.

        Returns
        -------
        The object and its distance (metres), or ``None`` if no object has a pose there.
        On the embedded and in-memory stores an in-memory spatial index answers (built
        on first use, refreshed after writes); on a remote store, SPARQL does.
        """
        p = readonly(point, (3,), name="point")
        if not self._backend.remote:
            index = self._spatial_index()
            got = index.nearest(np.array(p), frame)
            return None if got is None else NearestObject(got[0], got[1])
        rows = self._backend.select(
            Q.NEAREST_OBJECT,
            {"px": dbl(p[0]), "py": dbl(p[1]), "pz": dbl(p[2]), "frame": Literal(frame)},
        ).rows
        if not rows:
            return None
        d2 = as_float(json_to_node(rows[0]["d2"]))
        return NearestObject(rows[0]["object"]["value"], float(np.sqrt(max(d2, 0.0))))

    def _spatial_index(self) -> _SpatialIndex:
        if self._index is None or not self._index_loaded:
            index = _SpatialIndex()
            for r in self._backend.select(Q.OBJECT_POSITIONS).rows:
                index.set(
                    r["object"]["value"],
                    r["frame"]["value"],
                    (float(r["x"]["value"]), float(r["y"]["value"]), float(r["z"]["value"])),
                )
            self._index = index
            self._index_loaded = True
        return self._index

    def _episodes_index(self) -> EpisodeIndex:
        """The in-memory episode index (single-process stores), built on first use."""
        with self._lock:
            if self._episode_idx is None:
                q_eps, q_objs, q_kitchens = EpisodeIndex.QUERIES
                eps = self._backend.select(q_eps).rows
                objs = [r["o"]["value"] for r in self._backend.select(q_objs).rows]
                kitchen_rows = self._backend.select(q_kitchens).rows
                kitchens = [
                    (r["o"]["value"], r["k"]["value"])
                    for r in kitchen_rows
                    if r["k"]["type"] == "uri"
                ]
                self._episode_idx = EpisodeIndex.from_rows(eps, objs, kitchens)
            return self._episode_idx

    def objects_never_opened(self, *, kitchen: str | None = None) -> list[str]:
        """Objects no explore/open/teach/traverse episode has succeeded on, by IRI.

        On the embedded and in-memory stores an in-memory episode index answers (built on
        first use, refreshed by every write); on a remote store, SPARQL does.
        """
        if kitchen is not None:
            self._check_iri(kitchen)
        if not self._backend.remote:
            with self._lock:
                return self._episodes_index().never_opened(kitchen)
        if kitchen is None:
            rows = self._backend.select(Q.NEVER_OPENED).rows
        else:
            rows = self._backend.select(
                Q.NEVER_OPENED_IN_KITCHEN, {"kitchen": URIRef(kitchen)}
            ).rows
        return sorted({r["object"]["value"] for r in rows})

    def objects_last_failed(self, *, kitchen: str | None = None) -> list[LastFailure]:
        """Objects whose latest attempt (by start time) failed, with why, by object IRI.

        Answered like ``objects_never_opened`` (episode index, or SPARQL on a remote store).
        """
        if kitchen is not None:
            self._check_iri(kitchen)
        if not self._backend.remote:
            with self._lock:
                return self._episodes_index().last_failed(kitchen)
        if kitchen is None:
            rows = self._backend.select(Q.LAST_ATTEMPT_FAILED).rows
        else:
            rows = self._backend.select(
                Q.LAST_ATTEMPT_FAILED_IN_KITCHEN, {"kitchen": URIRef(kitchen)}
            ).rows
        rows.sort(key=lambda r: (r["object"]["value"], r["episode"]["value"]))
        out = []
        seen: set[str] = set()
        for r in rows:
            if r["object"]["value"] in seen:  # two latest episodes at the same instant
                continue
            seen.add(r["object"]["value"])
            mode = r.get("mode")
            out.append(
                LastFailure(
                    object=r["object"]["value"],
                    episode=r["episode"]["value"],
                    failure_mode=cast(
                        FailureMode | None,
                        None if mode is None else FAILURE_NAME.get(URIRef(mode["value"])),
                    ),
                    end=parse_datetime(json_to_node(r["end"])),
                )
            )
        return out

    def handles_not_cleaned_since(self, since: datetime) -> list[str]:
        """Handles with no succeeded ``clean`` episode that ended at or after ``since``
        (timezone-aware), by IRI."""
        if not isinstance(since, datetime) or since.tzinfo is None:
            raise InvalidInputError(f"since must be a timezone-aware datetime (got {since!r})")
        rows = self._backend.select(Q.HANDLES_NOT_CLEANED_SINCE, {"since": dt_literal(since)}).rows
        return sorted({r["handle"]["value"] for r in rows})

    def objects_by_kind(
        self, kind: ObjectKind | None = None, *, kitchen: str | None = None
    ) -> list[str]:
        """IRIs of the objects of ``kind`` (all kinds if ``None``), optionally in ``kitchen``."""
        if kind is not None and kind not in OBJECT_CLASS:
            raise InvalidInputError(
                f"object kind must be one of {', '.join(OBJECT_CLASS)} (got {kind!r})"
            )
        cls = AM.ArticulatedObject if kind is None else OBJECT_CLASS[kind]
        if kitchen is None:
            rows = self._backend.select(Q.OBJECTS_BY_KIND, {"class": cls}).rows
        else:
            self._check_iri(kitchen)
            rows = self._backend.select(
                Q.OBJECTS_BY_KIND_IN_KITCHEN, {"class": cls, "kitchen": URIRef(kitchen)}
            ).rows
        return sorted({r["object"]["value"] for r in rows})

    # import / export -------------------------------------------------------------------------
    def import_file(
        self, path: str | Path, *, format: str | None = None, robot: str | None = None
    ) -> ImportReport:
        """Import an RDF file (Turtle, N-Triples, RDF/XML/OWL) in one transaction.

        An artimap map (a file using artimap classes, e.g. an export) is merged into the
        map. Any other file keeps its original triples in its own named graph; a KnowRob 1
        map is also mapped into artimap objects, handles and prior models (typed
        ``am:LegacyResource``, checked against the loose SHACL profile). ``owl:imports``
        are never followed; blank nodes are skolemized.

        Raises
        ------
        InvalidInputError
            The file's format is unknown or it does not parse (the map is unchanged).
        ShapeViolationError
            The imported data violates the shapes (the map is unchanged).
        """
        file = Path(path)
        data = file.read_bytes()
        graph = skolemize(parse_file(file, format), SKOLEM_BASE)
        source = URIRef(file.resolve().as_uri())
        activity_extra: list[Triple] = []
        if uses_artimap_terms(graph):
            quads: list[Quad] = [(s, p, o, None) for s, p, o in graph]
            report = ImportReport(str(file), len(graph), None, False, 0, 0, 0)
        else:
            name = import_graph_name(data)
            quads = [(s, p, o, name) for s, p, o in graph]
            plans, n_obj, n_handle, n_model = knowrob_plans(graph)
            quads.extend((s, p, o, None) for s, p, o in triples_of_plans(plans))
            report = ImportReport(
                str(file), len(graph), str(name), bool(plans), n_obj, n_handle, n_model
            )
            activity_extra.append((URIRef("urn:placeholder"), AM.sourceGraph, name))
        self._commit(
            [],
            quads,
            robot=robot,
            activity_class=AM.MapImport,
            activity_extra=[(URIRef("urn:placeholder"), PROV.used, source), *activity_extra],
        )
        self._index_loaded = False
        return report

    def export(self, path: str | Path) -> int:
        """Write the map (its default graph) to ``path`` as Turtle; return the triple count."""
        g = self._backend.construct("CONSTRUCT { ?s ?p ?o } WHERE { ?s ?p ?o }")
        Path(path).write_bytes(to_turtle(g))
        return len(g)

    # whole-map operations --------------------------------------------------------------------
    def validate(self, *, progress: Callable[[str], None] | None = None) -> list[ShapeResult]:
        """Validate the whole map (the default graph) against the shapes; [] if it conforms.

        The core shapes are checked natively over an index of the whole map (pyshacl then
        words the violations of the failing nodes only); the SPARQL-constraint shapes run
        as one query each on the store. ``progress`` receives one line per phase.
        """
        say = progress or (lambda _msg: None)
        say("reading the map")
        triples = [(s, p, o) for s, p, o, g in self._backend.quads() if g is None]
        say(f"read {len(triples)} triples")

        def select(query: str) -> list[str]:
            rows = self._backend.select(query).rows
            return [r["this"]["value"] for r in rows if r.get("this", {}).get("type") == "uri"]

        return validate_triples(triples, select, self._context_graph, progress)

    def _context_graph(self, nodes: set[Node]) -> Graph:
        """The nodes' triples, the types of what they point to and their owners (for SHACL)."""
        data = Graph()
        own = self._backend.triples_of(nodes)
        for t in own:
            data.add(t)
        pointed = {o for _, _, o in own if isinstance(o, URIRef) and o not in nodes}
        owners: set[Node] = set()
        for pred in _OWNER_LINKS:
            for t in self._backend.triples_to(nodes, pred):
                data.add(t)
                owners.add(t[0])
        for t in self._backend.triples_of((pointed | owners) - nodes):
            if t[1] == RDF.type:
                data.add(t)
        return data

    def stats(self) -> dict[str, Any]:
        """Counts: triples, objects by kind, handles, models by kind and source, parts,
        episodes by outcome, named graphs."""

        def count(q: str) -> dict[str, int]:
            rows = self._backend.select(Q.PREFIX + q).rows
            return {
                r["k"]["value"].rsplit("#", 1)[-1]: int(r["n"]["value"]) for r in rows if "k" in r
            }

        def total(q: str) -> int:
            rows = self._backend.select(Q.PREFIX + q).rows
            return int(rows[0]["n"]["value"]) if rows else 0

        return {
            "store": self.store,
            "triples": total("SELECT (COUNT(*) AS ?n) WHERE { ?s ?p ?o }"),
            "objects": total("SELECT (COUNT(?o) AS ?n) WHERE { ?o a am:ArticulatedObject }"),
            "objects_by_kind": count(
                "SELECT ?k (COUNT(?o) AS ?n) WHERE { ?o a am:ArticulatedObject , ?k . "
                "VALUES ?k { am:Drawer am:CabinetDoor am:Refrigerator am:Dishwasher am:Oven "
                "am:RoomDoor } } GROUP BY ?k ORDER BY ?k"
            ),
            "kitchens": total("SELECT (COUNT(?k) AS ?n) WHERE { ?k a am:Kitchen }"),
            "handles": total("SELECT (COUNT(?h) AS ?n) WHERE { ?h a am:Handle }"),
            "models": total("SELECT (COUNT(?m) AS ?n) WHERE { ?m a am:ArticulationModel }"),
            "models_by_kind": count(
                "SELECT ?k (COUNT(?m) AS ?n) WHERE { ?m a ?k . VALUES ?k { am:RigidModel "
                "am:PrismaticModel am:RevoluteModel } } GROUP BY ?k ORDER BY ?k"
            ),
            "models_by_source": count(
                "SELECT ?k (COUNT(?m) AS ?n) WHERE { ?m am:modelSource ?k } GROUP BY ?k ORDER BY ?k"
            ),
            "parts": total("SELECT (COUNT(?p) AS ?n) WHERE { ?p a am:ReconstructedPart }"),
            "episodes": total("SELECT (COUNT(?e) AS ?n) WHERE { ?e a am:Episode }"),
            "episodes_by_outcome": count(
                "SELECT ?k (COUNT(?e) AS ?n) WHERE { ?e a am:Episode ; am:outcome ?k } "
                "GROUP BY ?k ORDER BY ?k"
            ),
            "named_graphs": sorted(str(g) for g in self._backend.named_graphs()),
        }

    def _check_iri(self, iri: str) -> None:
        if not isinstance(iri, str):
            raise InvalidInputError(f"expected an absolute IRI string (got {iri!r})")
        check_iri(iri)


def _subjects(triples: Iterable[Triple]) -> set[Node]:
    return {t[0] for t in triples}


def _violation_message(violations: Sequence[ShapeResult]) -> str:
    first = violations[0]
    more = (
        f" (and {len(violations) - 1} more: "
        + "; ".join(str(v) for v in violations[1:4])
        + (" ..." if len(violations) > 4 else "")
        + ")"
        if len(violations) > 1
        else ""
    )
    return f"write rejected by SHACL, map unchanged: {first}{more}"


def _to_node(value: Any) -> Node:
    if isinstance(value, URIRef | Literal):
        return value
    if isinstance(value, bool):
        return Literal(value)
    if isinstance(value, int):
        return Literal(value, datatype=XSD.integer)
    if isinstance(value, float):
        return dbl(value)
    if isinstance(value, str):
        return Literal(value)
    raise InvalidInputError(f"cannot bind a {type(value).__name__} in SPARQL: {value!r}")


def _handle_from_row(obj: str, row: Mapping[str, Mapping[str, str]]) -> HandleRecord:
    kind_t = row.get("kind")
    pose = None
    frame = "map"
    if all(k in row for k in ("frame", "x", "y", "z", "qx", "qy", "qz", "qw")):
        vals = [float(row[k]["value"]) for k in ("x", "y", "z", "qx", "qy", "qz", "qw")]
        pose = Pose(np.array(vals[:3]), np.array(vals[3:]))
        frame = row["frame"]["value"]
    spec = _lit_value(row.get("specular"))
    length = _lit_value(row.get("length"))
    return HandleRecord(
        iri=row["handle"]["value"],
        object=obj,
        kind=cast(
            Any, None if kind_t is None else KIND_OF_HANDLE_CLASS.get(URIRef(kind_t["value"]))
        ),
        pose=pose,
        specular=None if spec is None else spec.lower() in ("true", "1"),
        length=None if length is None else float(length),
        frame=frame,
    )


def _skolem(b: BNode, table: dict[BNode, URIRef]) -> URIRef:
    got = table.get(b)
    if got is None:
        got = URIRef(SKOLEM_BASE + uuid.uuid4().hex)
        table[b] = got
    return got


def _skolemize_quads(quads: Sequence[Quad]) -> list[Quad]:
    table: dict[BNode, URIRef] = {}
    out: list[Quad] = []
    for s, p, o, g in quads:
        if isinstance(s, BNode):
            s = _skolem(s, table)
        if isinstance(o, BNode):
            o = _skolem(o, table)
        out.append((s, p, o, g))
    return out


def _skolemize_graph(g: Graph) -> Graph:
    table: dict[BNode, URIRef] = {}
    out = Graph()
    for s, p, o in g:
        if isinstance(s, BNode):
            s = _skolem(s, table)
        if isinstance(o, BNode):
            o = _skolem(o, table)
        out.add((s, p, o))
    return out


def _ground_data_update(sparql: str) -> tuple[list[Quad], list[Quad]] | None:
    """(delete, insert) if ``sparql`` is only INSERT DATA / DELETE DATA; else None."""
    from rdflib.plugins.sparql.algebra import translateUpdate
    from rdflib.plugins.sparql.parser import parseUpdate

    try:
        algebra = translateUpdate(parseUpdate(sparql))
    except Exception:  # rdflib's parser lags behind Oxigraph's: fall back to staging
        return None
    delete: list[Quad] = []
    insert: list[Quad] = []
    for op in algebra.algebra:
        if op.name not in ("InsertData", "DeleteData"):
            return None
        target = insert if op.name == "InsertData" else delete
        for t in op.triples or []:
            target.append((t[0], t[1], t[2], None))
        for g, triples in (op.quads or {}).items():
            for t in triples:
                target.append((t[0], t[1], t[2], URIRef(str(g))))
    return delete, insert


_KEYWORD = re.compile(r"[A-Za-z_]+")


def _tokens(text: str) -> list[tuple[str, int, int]]:
    """Top-level tokens of a SPARQL text: ("kw", start, end) words, ("{", i, i+1), ("}", ...),
    (";", ...); strings, IRIs, variables and comments are skipped."""
    out: list[tuple[str, int, int]] = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j + 1
        elif c in "\"'":
            q3 = text[i : i + 3]
            if q3 in ('"""', "'''"):
                j = text.find(q3, i + 3)
                i = n if j < 0 else j + 3
            else:
                j = i + 1
                while j < n and text[j] != c:
                    j += 2 if text[j] == "\\" else 1
                i = j + 1
        elif c == "<":
            j = text.find(">", i)
            # '<' as an operator is followed by a space or a digit in practice; an IRI has no space
            if j > 0 and not any(ch.isspace() or ch in '{}"' for ch in text[i:j]):
                i = j + 1
            else:
                i += 1
        elif c in "?$":
            i += 1
            while i < n and (text[i].isalnum() or text[i] == "_"):
                i += 1
        elif c in "{};":
            out.append((c, i, i + 1))
            i += 1
        elif c.isalpha() or c == "_":
            m = _KEYWORD.match(text, i)
            assert m is not None
            j = m.end()
            # skip prefixed names (am:x) and language tags
            while j < n and (text[j].isalnum() or text[j] in ":_-."):
                j += 1
            word = text[i:j]
            out.append(("kw:" + word.upper() if ":" not in word else "name", i, j))
            i = j
        else:
            i += 1
    return out


def _modify_as_constructs(sparql: str) -> tuple[str | None, str | None] | None:
    """For one ``DELETE {A} INSERT {B} WHERE {W}`` (either template optional, or ``DELETE
    WHERE {W}``) on the default graph: the CONSTRUCT queries of A and B over W. ``None`` if
    the update has another form (several operations, WITH, USING, GRAPH in a template)."""
    toks = _tokens(sparql)
    depth = 0
    top: list[tuple[str, int, int]] = []  # top-level keywords and braces with depth
    blocks: list[tuple[int, int]] = []  # top-level {...} spans
    start = -1
    for kind, i, j in toks:
        if kind == "{":
            if depth == 0:
                start = i
            depth += 1
        elif kind == "}":
            depth -= 1
            if depth < 0:
                return None
            if depth == 0:
                blocks.append((start, j))
                top.append(("block", start, j))
        elif depth == 0:
            if kind == ";":
                return None
            top.append((kind, i, j))
    if depth != 0:
        return None
    words = [t for t in top if t[0].startswith("kw:")]
    first = next((t for t in words if t[0] in ("kw:DELETE", "kw:INSERT")), None)
    if first is None or any(t[0] in ("kw:WITH", "kw:USING", "kw:DATA", "kw:LOAD") for t in words):
        return None
    prologue = sparql[: first[1]]
    rest = [t for t in top if t[1] >= first[1]]
    templates: dict[str, str] = {}
    where: str | None = None
    k = 0
    while k < len(rest):
        kind = rest[k][0]
        if kind in ("kw:DELETE", "kw:INSERT") and k + 1 < len(rest):
            nxt = rest[k + 1]
            if nxt[0] == "kw:WHERE" and kind == "kw:DELETE" and k + 2 < len(rest):
                body = sparql[rest[k + 2][1] : rest[k + 2][2]]
                templates["delete"] = body
                where = body
                k += 3
                continue
            if nxt[0] != "block":
                return None
            templates[kind[3:].lower()] = sparql[nxt[1] : nxt[2]]
            k += 2
        elif kind == "kw:WHERE" and k + 1 < len(rest) and rest[k + 1][0] == "block":
            where = sparql[rest[k + 1][1] : rest[k + 1][2]]
            k += 2
        else:
            return None
    if where is None or not templates:
        return None
    if any(_tokens_have_graph(t) for t in templates.values()):
        return None

    def construct(name: str) -> str | None:
        tmpl = templates.get(name)
        return None if tmpl is None else f"{prologue}CONSTRUCT {tmpl} WHERE {where}"

    return construct("delete"), construct("insert")


def _tokens_have_graph(text: str) -> bool:
    return any(kind == "kw:GRAPH" for kind, _, _ in _tokens(text))
