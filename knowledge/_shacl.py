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
from collections.abc import Iterable
from dataclasses import dataclass

import pyoxigraph as ox
import pyshacl
from rdflib import RDF, Graph, Namespace, URIRef
from rdflib.namespace import SH
from rdflib.term import Node

from knowledge._store import to_ox
from knowledge.namespaces import ARTIMAP
from ontologies import path_of

__all__ = ["AMS", "ShapeResult", "shapes_graph", "validate_graph"]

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


def validate_graph(data: Graph, focus: Iterable[Node] | None = None) -> list[ShapeResult]:
    """Validate the nodes ``focus`` of ``data`` (all nodes if ``None``); return violations.

    ``data`` must hold every triple of the focus nodes, the ``rdf:type`` of the nodes they
    point to and the incoming ``am:hasHandle`` links of handles. Violations on other nodes
    (context nodes that ``data`` holds only in part) are dropped. ``data`` is not modified.
    """
    focus_set = None if focus is None else {n for n in focus if isinstance(n, URIRef)}
    if focus_set is not None and not focus_set:
        return []
    core, strict, sparql = _shapes()
    legacy = set(data.subjects(RDF.type, ARTIMAP.LegacyResource))

    def wanted(node: Node | None, shape: Node | None) -> bool:
        if focus_set is not None and node not in focus_set:
            return False
        return not (node in legacy and shape in strict)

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
                    path=_short(report.value(res, SH.resultPath)) or None,
                    message=str(report.value(res, SH.resultMessage) or "violation"),
                )
            )
    results.extend(_sparql_results(data, focus_set, sparql))
    results.sort(key=lambda r: (r.focus, r.shape, r.path or "", r.message))
    return results


def _sparql_results(
    data: Graph, focus: set[URIRef] | None, shapes: tuple[_SparqlShape, ...]
) -> list[ShapeResult]:
    store = ox.Store()
    store.extend(
        ox.Quad(to_ox(s), to_ox(p), to_ox(o), ox.DefaultGraph())  # type: ignore[arg-type]
        for s, p, o in data
    )
    out: list[ShapeResult] = []
    this = ox.Variable("this")
    for shape in shapes:
        nodes: set[Node] = set()
        for target in shape.targets:
            nodes.update(data.subjects(RDF.type, target))
        for node in sorted(nodes, key=str):
            if not isinstance(node, URIRef) or (focus is not None and node not in focus):
                continue
            res = store.query(shape.select, substitutions={this: ox.NamedNode(str(node))})
            if any(True for _ in res):  # type: ignore[union-attr]
                out.append(ShapeResult(_short(shape.shape), str(node), None, shape.message))
    return out
