"""SHACL validation of map writes: pyshacl on the affected subgraph, SPARQL constraints on Oxigraph.

``ontologies/shapes.ttl`` groups its shapes in profiles (``ams:profile``): ``ams:common``
shapes apply to every node, ``ams:strict`` ones to the nodes artimap writes itself, and
``ams:loose`` ones to ``am:LegacyResource`` nodes (imported maps), which are exempt from the
strict shapes. Shapes with SPARQL-based constraints (``sh:sparql``) are evaluated here with
Oxigraph's engine (``$this`` pre-bound to each focus node, as SHACL defines); pyshacl would
parse each query with rdflib on every call, which costs more than the rest of a write.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import dataclass

import pyoxigraph as ox
import pyshacl
from rdflib import RDF, BNode, Graph, Namespace, URIRef
from rdflib.namespace import SH
from rdflib.term import Node

from knowledge._shacl_native import native_shapes
from knowledge._store import to_ox
from knowledge.namespaces import ARTIMAP
from ontologies import path_of

__all__ = [
    "AMS",
    "ShapeResult",
    "native_verdicts",
    "pyshacl_verdicts",
    "shapes_graph",
    "sparql_results",
    "validate_graph",
    "validate_triples",
]

Triple = tuple[Node, Node, Node]

#: Namespace of the shapes (``ams:``).
AMS = Namespace("https://w3id.org/artimap/shapes#")


@dataclass(frozen=True, slots=True, eq=False)
class ShapeResult:
    """One SHACL violation: the shape, the focus node, the path and a message."""

    shape: str
    focus: str
    path: str | None
    message: str

    def __str__(self) -> str:
        where = f" {self.path}" if self.path else ""
        return f"{self.shape} on <{self.focus}>{where}: {self.message}"


@dataclass(frozen=True, slots=True)
class _SparqlShape:
    shape: URIRef
    targets: tuple[URIRef, ...]
    select: str
    message: str


@functools.cache
def shapes_graph() -> Graph:
    """The parsed shapes graph (cached; do not modify)."""
    return Graph().parse(path_of("shapes.ttl"), format="turtle")


@functools.cache
def _shapes() -> tuple[tuple[URIRef, ...], frozenset[URIRef], tuple[_SparqlShape, ...]]:
    """(pyshacl shapes, the strict ones among them, SPARQL-constraint shapes)."""
    g = shapes_graph()
    core: list[URIRef] = []
    strict: set[URIRef] = set()
    sparql: list[_SparqlShape] = []
    for shape in sorted(s for s in g.subjects(RDF.type, SH.NodeShape) if isinstance(s, URIRef)):
        constraint = g.value(shape, SH.sparql)
        if constraint is not None:
            targets = tuple(t for t in g.objects(shape, SH.targetClass) if isinstance(t, URIRef))
            sparql.append(
                _SparqlShape(
                    shape,
                    targets,
                    str(g.value(constraint, SH.select)),
                    str(g.value(constraint, SH.message) or "SPARQL constraint violated"),
                )
            )
            continue
        core.append(shape)
        if (shape, AMS.profile, AMS.strict) in g:
            strict.add(shape)
    return tuple(core), frozenset(strict), tuple(sparql)


def _short(node: Node | None) -> str:
    if node is None:
        return ""
    text = str(node)
    for prefix, ns in (("am:", str(ARTIMAP)), ("ams:", str(AMS))):
        if text.startswith(ns):
            return prefix + text[len(ns) :]
    return text


def _node_shape(shape: Node | None) -> Node | None:
    """The named node shape behind a (blank) property shape of a result."""
    g = shapes_graph()
    seen = 0
    while shape is not None and not isinstance(shape, URIRef) and seen < 5:
        parent = g.value(None, SH.property, shape)
        if parent is None:
            parent = g.value(None, SH.qualifiedValueShape, shape)
        if parent is None:
            parent = g.value(None, SH["or"], shape)
        shape = parent
        seen += 1
    return shape


def _keep_filter(
    focus: set[URIRef] | None, legacy: set[Node], strict: frozenset[URIRef]
) -> Callable[[Node | None, Node | None], bool]:
    def wanted(node: Node | None, shape: Node | None) -> bool:
        if focus is not None and node not in focus:
            return False
        return not (node in legacy and shape in strict)

    return wanted


def _result_path(report: Graph, res: Node) -> str | None:
    path = report.value(res, SH.resultPath)
    if isinstance(path, BNode):
        inner = report.value(path, SH.inversePath)
        if inner is not None:
            return "^" + _short(inner)
    return _short(path) or None


def _pyshacl_results(
    data: Graph, wanted: Callable[[Node | None, Node | None], bool]
) -> list[ShapeResult]:
    """pyshacl's results on ``data`` for the core shapes, kept where ``wanted``."""
    core, _, _ = _shapes()
    results: list[ShapeResult] = []
    conforms, report, _ = pyshacl.validate(
        data,
        shacl_graph=shapes_graph(),
        use_shapes=list(core),
        inference="none",
        inplace=True,
        advanced=False,
    )
    if not conforms and isinstance(report, Graph):
        for res in report.subjects(RDF.type, SH.ValidationResult):
            node = report.value(res, SH.focusNode)
            shape = _node_shape(report.value(res, SH.sourceShape))
            if not wanted(node, shape):
                continue
            results.append(
                ShapeResult(
                    shape=_short(shape),
                    focus=str(node),
                    path=_result_path(report, res),
                    message=str(report.value(res, SH.resultMessage) or "violation"),
                )
            )
    return results


def native_verdicts(
    data: Graph | Iterable[Triple], focus: Iterable[Node] | None = None
) -> set[tuple[str, str, str]]:
    """(shape, focus node, path) of each core-shape violation by the native evaluator.

    Legacy nodes are exempt from the strict shapes, as in ``validate_graph``. For tests
    comparing the native evaluator with pyshacl (``pyshacl_verdicts``).
    """
    core, strict, _ = _shapes()
    native = native_shapes(core)
    index = native.index(data)
    focus_set = None if focus is None else {n for n in focus if isinstance(n, URIRef)}
    wanted = _keep_filter(focus_set, index.by_type.get(ARTIMAP.LegacyResource, set()), strict)
    return {
        (_short(shape), str(node), _short_path(path))
        for shape, node, path in native.violations(index, focus_set)  # type: ignore[arg-type]
        if wanted(node, shape)
    }


def pyshacl_verdicts(data: Graph, focus: Iterable[Node] | None = None) -> set[tuple[str, str, str]]:
    """(shape, focus node, path) of each core-shape violation by pyshacl (see above)."""
    _, strict, _ = _shapes()
    focus_set = None if focus is None else {n for n in focus if isinstance(n, URIRef)}
    legacy = set(data.subjects(RDF.type, ARTIMAP.LegacyResource))
    return {
        (r.shape, r.focus, r.path or "")
        for r in _pyshacl_results(data, _keep_filter(focus_set, legacy, strict))
    }


def _short_path(path: str) -> str:
    if path.startswith("^"):
        return "^" + _short(URIRef(path[1:]))
    return _short(URIRef(path))


def validate_graph(
    data: Graph | Collection[Triple], focus: Iterable[Node] | None = None
) -> list[ShapeResult]:
    """Validate the nodes ``focus`` of ``data`` (all nodes if ``None``); return violations.

    ``data`` must hold every triple of the focus nodes, the ``rdf:type`` of the nodes they
    point to and the incoming ``am:hasHandle`` links of handles. Violations on other nodes
    (context nodes that ``data`` holds only in part) are dropped. ``data`` (a graph or a
    collection of triples) is not modified.

    The core shapes are checked by the native evaluator (``knowledge._shacl_native``);
    only when it finds violations does pyshacl run, on the failing nodes, to word them.
    """
    focus_set = None if focus is None else {n for n in focus if isinstance(n, URIRef)}
    if focus_set is not None and not focus_set:
        return []
    core, strict, sparql = _shapes()
    native = native_shapes(core)
    index = native.index(data)
    legacy = index.by_type.get(ARTIMAP.LegacyResource, set())
    results: list[ShapeResult] = []
    if native.supported:
        wanted = _keep_filter(focus_set, legacy, strict)
        failing = {
            node
            for shape, node, _ in native.violations(index, focus_set)  # type: ignore[arg-type]
            if wanted(node, shape)
        }
        if failing:
            keep = _keep_filter({n for n in failing if isinstance(n, URIRef)}, legacy, strict)
            results.extend(_pyshacl_results(_as_graph(data), keep))
    else:
        results.extend(_pyshacl_results(_as_graph(data), _keep_filter(focus_set, legacy, strict)))
    # the SPARQL shapes see only the predicates they name (and the target types)
    mentioned = _sparql_predicates()
    store = ox.Store()
    store.extend(
        ox.Quad(to_ox(s), to_ox(p), to_ox(o), ox.DefaultGraph())  # type: ignore[arg-type]
        for s, p, o in data
        if p in mentioned
    )
    results.extend(sparql_results(_store_select(store), focus_set, sparql))
    results.sort(key=lambda r: (r.focus, r.shape, r.path or "", r.message))
    return results


def _as_graph(data: Graph | Collection[Triple]) -> Graph:
    if isinstance(data, Graph):
        return data
    g = Graph()
    for t in data:
        g.add(t)
    return g


@functools.cache
def _sparql_predicates() -> frozenset[Node]:
    """rdf:type and every IRI the SPARQL-constraint shapes name (their predicates)."""
    found: set[Node] = {RDF.type}
    for shape in _shapes()[2]:
        found.update(URIRef(iri) for iri in re.findall(r"<([^<>\s]+)>", shape.select))
    return frozenset(found)


#: Runs a SELECT on some store and returns the IRIs bound to ``?this``.
SelectThis = Callable[[str], list[str]]


def _store_select(store: ox.Store) -> SelectThis:
    def run(query: str) -> list[str]:
        res = store.query(query)
        return [
            sol["this"].value  # type: ignore[index, union-attr]
            for sol in res  # type: ignore[union-attr]
            if isinstance(sol["this"], ox.NamedNode)  # type: ignore[index]
        ]

    return run


def sparql_shape_query(shape: _SparqlShape) -> str:
    """One query answering a SPARQL-constraint shape for all its target nodes at once."""
    inner = shape.select.replace("$this", "?this")
    targets = " ".join(f"<{t}>" for t in shape.targets)
    return (
        "SELECT DISTINCT ?this WHERE { VALUES ?target_class { "
        + targets
        + " } ?this a ?target_class . { "
        + inner
        + " } }"
    )


def sparql_results(
    select: SelectThis, focus: set[URIRef] | None, shapes: Sequence[_SparqlShape] | None = None
) -> list[ShapeResult]:
    """Violations of the SPARQL-constraint shapes, one query per shape on the store."""
    if shapes is None:
        shapes = _shapes()[2]
    out: list[ShapeResult] = []
    for shape in shapes:
        for node in sorted(set(select(sparql_shape_query(shape)))):
            if focus is not None and URIRef(node) not in focus:
                continue
            out.append(ShapeResult(_short(shape.shape), node, None, shape.message))
    return out


def validate_triples(
    triples: Iterable[Triple],
    select: SelectThis,
    fetch_context: Callable[[set[Node]], Graph],
    progress: Callable[[str], None] | None = None,
) -> list[ShapeResult]:
    """Validate a whole map given as ``triples`` (its default graph).

    The native evaluator checks every node; pyshacl then words the violations on the
    subgraph ``fetch_context(failing nodes)``; ``select`` runs the SPARQL-constraint shapes
    on the store itself (one query per shape).
    """
    core, strict, sparql = _shapes()
    native = native_shapes(core)
    say = progress or (lambda _msg: None)
    index = native.index(triples)
    say(f"indexed {len(index.out)} nodes; checking the core shapes")
    legacy = index.by_type.get(ARTIMAP.LegacyResource, set())
    wanted = _keep_filter(None, legacy, strict)
    results: list[ShapeResult] = []
    if native.supported:
        failing = {
            node
            for shape, node, _ in native.violations(index, None)  # type: ignore[arg-type]
            if wanted(node, shape)
        }
        if failing:
            say(f"{len(failing)} nodes violate core shapes; collecting the messages")
            data = fetch_context(failing)
            keep = _keep_filter({n for n in failing if isinstance(n, URIRef)}, legacy, strict)
            results.extend(_pyshacl_results(data, keep))
    else:
        data = Graph()
        for t in triples:
            data.add(t)
        results.extend(_pyshacl_results(data, wanted))
    say("checking the SPARQL-constraint shapes")
    results.extend(sparql_results(select, None, sparql))
    results.sort(key=lambda r: (r.focus, r.shape, r.path or "", r.message))
    return results
