"""A native-Python evaluator of the SHACL Core constraints that ``ontologies/shapes.ttl`` uses.

pyshacl costs tens of milliseconds per focus node, which makes bulk loads and whole-map
validation take minutes. This module reads the same shapes graph and evaluates the
constraint components artimap's shapes use (``sh:targetClass``; property shapes with an IRI
or ``sh:inversePath`` path and ``sh:minCount``, ``sh:maxCount``, ``sh:class``,
``sh:datatype``, ``sh:in``, ``sh:or`` of ``sh:class`` shapes, ``sh:lessThanOrEquals``,
``sh:minExclusive``, ``sh:minInclusive``, ``sh:maxInclusive``, ``sh:minLength``,
``sh:pattern``, ``sh:qualifiedValueShape`` with ``sh:in`` and qualified min/max counts)
over an in-memory index of the data. It answers *which (shape, focus node, path) fail*;
``knowledge._shacl`` then asks pyshacl for its messages on the failing nodes only, so the
errors users see are pyshacl's. A shape using any other component makes
``native_supported()`` false and ``knowledge._shacl`` falls back to pyshacl alone.

A test checks that this evaluator and pyshacl give the same verdicts on a corpus of good
and bad records (``tests/knowledge/test_shacl_native.py``).
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable
from dataclasses import dataclass
from decimal import Decimal
from typing import Any

from rdflib import RDF, XSD, BNode, Graph, Literal, URIRef
from rdflib.collection import Collection
from rdflib.namespace import SH
from rdflib.term import Node

__all__ = ["DataIndex", "NativeShapes", "native_shapes"]

Triple = tuple[Node, Node, Node]

#: Constraint parameters of property shapes that the evaluator understands.
_KNOWN_PARAMS = frozenset(
    {
        SH.path,
        SH.minCount,
        SH.maxCount,
        SH["class"],
        SH.datatype,
        SH["in"],
        SH["or"],
        SH.lessThanOrEquals,
        SH.minExclusive,
        SH.minInclusive,
        SH.maxInclusive,
        SH.minLength,
        SH.pattern,
        SH.qualifiedValueShape,
        SH.qualifiedMinCount,
        SH.qualifiedMaxCount,
        SH.message,
        SH.name,
        SH.description,
    }
)

_NUMERIC = frozenset(
    {
        XSD.double,
        XSD.float,
        XSD.decimal,
        XSD.integer,
        XSD.int,
        XSD.long,
        XSD.short,
        XSD.nonNegativeInteger,
        XSD.positiveInteger,
    }
)


@dataclass(frozen=True, slots=True)
class _Prop:
    """One property shape of a node shape, with the parameters the evaluator needs."""

    shape: URIRef
    path: URIRef
    inverse: bool
    min_count: int | None
    max_count: int | None
    cls: URIRef | None
    or_classes: tuple[URIRef, ...] | None
    datatype: URIRef | None
    in_: frozenset[Node] | None
    less_eq: URIRef | None
    min_excl: Literal | None
    min_incl: Literal | None
    max_incl: Literal | None
    min_length: int | None
    pattern: re.Pattern[str] | None
    q_in: frozenset[Node] | None
    q_min: int | None
    q_max: int | None

    @property
    def path_text(self) -> str:
        return ("^" if self.inverse else "") + str(self.path)


class DataIndex:
    """Triples indexed by subject and predicate (plus the inverse of selected predicates)."""

    def __init__(self, triples: Iterable[Triple], inverse: Iterable[Node] = ()) -> None:
        inv = frozenset(inverse)
        self.out: dict[Node, dict[Node, list[Node]]] = {}
        self.inv: dict[Node, dict[Node, list[Node]]] = {}
        self.by_type: dict[Node, set[Node]] = {}
        for s, p, o in triples:
            self.out.setdefault(s, {}).setdefault(p, []).append(o)
            if p == RDF.type:
                self.by_type.setdefault(o, set()).add(s)
            if p in inv:
                self.inv.setdefault(o, {}).setdefault(p, []).append(s)

    @classmethod
    def of_graph(cls, graph: Graph, inverse: Iterable[Node] = ()) -> DataIndex:
        return cls(graph, inverse)

    def values(self, node: Node, path: Node, inverse: bool) -> list[Node]:
        table = self.inv if inverse else self.out
        got = table.get(node)
        if got is None:
            return []
        return got.get(path, [])

    def has_type(self, node: Node, cls: Node) -> bool:
        return node in self.by_type.get(cls, ())


def _as_int(node: Node | None) -> int | None:
    return None if node is None else int(node)  # type: ignore[call-overload]


class NativeShapes:
    """The core shapes of a shapes graph, prepared for native evaluation.

    Parameters
    ----------
    graph : the shapes graph.
    shapes : the node shapes to evaluate (others are ignored).
    """

    def __init__(self, graph: Graph, shapes: Iterable[URIRef]) -> None:
        self.supported = True
        self.targets: dict[URIRef, list[URIRef]] = {}  # node shape -> target classes
        self.props: dict[URIRef, list[_Prop]] = {}
        for shape in shapes:
            self.targets[shape] = sorted(
                t for t in graph.objects(shape, SH.targetClass) if isinstance(t, URIRef)
            )
            for pred in graph.predicates(shape, None):
                if pred not in (RDF.type, SH.targetClass, SH.property) and str(pred).startswith(
                    str(SH)
                ):
                    self.supported = False  # node-level constraints are not handled here
            props = []
            for ps in graph.objects(shape, SH.property):
                prop = self._prop(graph, shape, ps)
                if prop is None:
                    self.supported = False
                else:
                    props.append(prop)
            self.props[shape] = props
        self.inverse_predicates = frozenset(
            p.path for props in self.props.values() for p in props if p.inverse
        )

    def _prop(self, g: Graph, shape: URIRef, ps: Node) -> _Prop | None:
        for pred in g.predicates(ps, None):
            if pred != RDF.type and pred not in _KNOWN_PARAMS:
                return None
        path = g.value(ps, SH.path)
        inverse = False
        if isinstance(path, BNode):
            inner = g.value(path, SH.inversePath)
            if not isinstance(inner, URIRef) or len(list(g.predicate_objects(path))) != 1:
                return None
            path, inverse = inner, True
        if not isinstance(path, URIRef):
            return None
        in_list = g.value(ps, SH["in"])
        or_list = g.value(ps, SH["or"])
        or_classes: tuple[URIRef, ...] | None = None
        if or_list is not None:
            classes = []
            for member in Collection(g, or_list):
                preds = set(g.predicates(member, None))
                cls = g.value(member, SH["class"])
                if preds - {RDF.type} != {SH["class"]} or not isinstance(cls, URIRef):
                    return None
                classes.append(cls)
            or_classes = tuple(classes)
        q_shape = g.value(ps, SH.qualifiedValueShape)
        q_in: frozenset[Node] | None = None
        if q_shape is not None:
            preds = set(g.predicates(q_shape, None)) - {RDF.type}
            q_list = g.value(q_shape, SH["in"])
            if preds != {SH["in"]} or q_list is None:
                return None
            q_in = frozenset(Collection(g, q_list))
        pattern = g.value(ps, SH.pattern)
        cls_v = g.value(ps, SH["class"])
        dt_v = g.value(ps, SH.datatype)
        le_v = g.value(ps, SH.lessThanOrEquals)

        def lit(pred: URIRef) -> Literal | None:
            v = g.value(ps, pred)
            return v if isinstance(v, Literal) else None

        return _Prop(
            shape=shape,
            path=path,
            inverse=inverse,
            min_count=_as_int(g.value(ps, SH.minCount)),
            max_count=_as_int(g.value(ps, SH.maxCount)),
            cls=cls_v if isinstance(cls_v, URIRef) else None,
            or_classes=or_classes,
            datatype=dt_v if isinstance(dt_v, URIRef) else None,
            in_=None if in_list is None else frozenset(Collection(g, in_list)),
            less_eq=le_v if isinstance(le_v, URIRef) else None,
            min_excl=lit(SH.minExclusive),
            min_incl=lit(SH.minInclusive),
            max_incl=lit(SH.maxInclusive),
            min_length=_as_int(g.value(ps, SH.minLength)),
            pattern=None if pattern is None else re.compile(str(pattern)),
            q_in=q_in,
            q_min=_as_int(g.value(ps, SH.qualifiedMinCount)),
            q_max=_as_int(g.value(ps, SH.qualifiedMaxCount)),
        )

    def index(self, triples: Iterable[Triple]) -> DataIndex:
        """An index of ``triples`` suited to these shapes."""
        return DataIndex(triples, self.inverse_predicates)

    def violations(
        self, data: DataIndex, focus: set[Node] | None = None
    ) -> set[tuple[URIRef, Node, str]]:
        """(node shape, focus node, path) of every violation (``focus``: only these nodes)."""
        out: set[tuple[URIRef, Node, str]] = set()
        for shape, classes in self.targets.items():
            nodes: set[Node] = set()
            for cls in classes:
                nodes |= data.by_type.get(cls, set())
            if focus is not None:
                nodes &= focus
            props = self.props[shape]
            for node in nodes:
                for prop in props:
                    if not _conforms(prop, node, data):
                        out.add((shape, node, prop.path_text))
        return out


def _conforms(p: _Prop, node: Node, data: DataIndex) -> bool:
    values = data.values(node, p.path, p.inverse)
    n = len(values)
    if p.min_count is not None and n < p.min_count:
        return False
    if p.max_count is not None and n > p.max_count:
        return False
    if p.q_in is not None:
        q = sum(1 for v in values if v in p.q_in)
        if (p.q_min is not None and q < p.q_min) or (p.q_max is not None and q > p.q_max):
            return False
    if not values:
        return True
    for v in values:
        if p.cls is not None and not data.has_type(v, p.cls):
            return False
        if p.or_classes is not None and not any(data.has_type(v, c) for c in p.or_classes):
            return False
        if p.datatype is not None and not _has_datatype(v, p.datatype):
            return False
        if p.in_ is not None and v not in p.in_:
            return False
        if p.min_excl is not None and not _compare(v, p.min_excl, "gt"):
            return False
        if p.min_incl is not None and not _compare(v, p.min_incl, "ge"):
            return False
        if p.max_incl is not None and not _compare(v, p.max_incl, "le"):
            return False
        if p.min_length is not None and (isinstance(v, BNode) or len(str(v)) < p.min_length):
            return False
        if p.pattern is not None and (isinstance(v, BNode) or not p.pattern.search(str(v))):
            return False
    if p.less_eq is not None:
        for other in data.values(node, p.less_eq, False):
            for v in values:
                if not _compare(v, other, "le"):
                    return False
    return True


def _has_datatype(v: Node, dt: URIRef) -> bool:
    if not isinstance(v, Literal):
        return False
    if v.datatype is None:
        return dt == XSD.string and not v.language
    return v.datatype == dt and not v.ill_typed


def _value(v: Node) -> Any:
    """A comparable Python value of a literal, or None if it has none."""
    if not isinstance(v, Literal) or v.ill_typed:
        return None
    if v.datatype in _NUMERIC:
        py = v.toPython()
        if isinstance(py, bool) or not isinstance(py, int | float | Decimal):
            return None
        return ("num", float(py))
    if v.datatype == XSD.dateTime:
        py = v.toPython()
        if getattr(py, "tzinfo", None) is None:
            return ("naive-dt", py)
        return ("dt", py)
    if v.datatype is None and not v.language:
        return ("str", str(v))
    return None


def _compare(a: Node, b: Node, op: str) -> bool:
    """``a op b`` on literal values; incomparable values do not conform (as in SHACL)."""
    va, vb = _value(a), _value(b)
    if va is None or vb is None or va[0] != vb[0]:
        return False
    x, y = va[1], vb[1]
    if op == "gt":
        return bool(x > y)
    if op == "ge":
        return bool(x >= y)
    return bool(x <= y)


@functools.cache
def native_shapes(shapes: tuple[URIRef, ...]) -> NativeShapes:
    """The native evaluator of ``shapes`` from artimap's shapes graph (cached)."""
    from knowledge._shacl import shapes_graph

    return NativeShapes(shapes_graph(), shapes)
