"""Query results as SPARQL 1.1 Query Results JSON terms, and evaluation within limits.

``QueryResult`` holds a SELECT table, an ASK boolean or CONSTRUCT/DESCRIBE triples as JSON
terms (``{"type": ..., "value": ...}``), so that embedded (Oxigraph) and remote (SPARQL
endpoint) results look the same to every serializer. ``evaluate_limited`` streams the
solutions of a query on an in-process Oxigraph store and stops at a deadline, a row limit
or a cancel request, without materialising more than the limit.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import pyoxigraph as ox
from rdflib import BNode, Graph, URIRef
from rdflib import Literal as RdfLiteral
from rdflib.term import Node

from articulation.errors import ArtimapError, InvalidInputError, StoreError
from knowledge._store import JsonTerm, ox_to_json

__all__ = [
    "QueryLimitError",
    "QueryResult",
    "evaluate_limited",
    "node_to_json",
    "ox_to_json",
    "result_from_json",
]

XSD_STRING = "http://www.w3.org/2001/XMLSchema#string"

#: How many solutions are read between two checks of the deadline and the cancel flag.
CHECK_EVERY = 64
#: Solutions between two calls of ``evaluate_limited``'s ``pause`` (a slice of work).
PAUSE_EVERY = 16


class QueryLimitError(ArtimapError):
    """A query stopped at a limit: ``reason`` is ``"timeout"``, ``"too_many_results"`` or
    ``"cancelled"``; ``limit`` is the limit in force (seconds or rows)."""

    def __init__(self, reason: str, limit: float | None, message: str) -> None:
        super().__init__(message)
        self.reason = reason
        self.limit = limit


@dataclass(frozen=True, slots=True, eq=False)
class QueryResult:
    """The result of one query: a table (SELECT), a boolean (ASK) or triples (graph).

    Attributes
    ----------
    form : ``"select"``, ``"ask"`` or ``"graph"`` (CONSTRUCT / DESCRIBE).
    variables : projected variable names (SELECT).
    rows : one dict per solution, variable -> JSON term (unbound variables absent).
    boolean : the answer of an ASK.
    triples : (subject, predicate, object) JSON terms (graph queries).
    """

    form: Literal["select", "ask", "graph"]
    variables: tuple[str, ...] = ()
    rows: Sequence[dict[str, JsonTerm]] = ()
    boolean: bool | None = None
    triples: Sequence[tuple[JsonTerm, JsonTerm, JsonTerm]] = field(default_factory=tuple)

    @property
    def size(self) -> int:
        """Number of solutions or triples (1 for ASK)."""
        if self.form == "select":
            return len(self.rows)
        if self.form == "graph":
            return len(self.triples)
        return 1

    def as_json(self) -> dict[str, Any]:
        """SPARQL 1.1 Query Results JSON (SELECT / ASK)."""
        if self.form == "ask":
            return {"head": {}, "boolean": bool(self.boolean)}
        return {"head": {"vars": list(self.variables)}, "results": {"bindings": list(self.rows)}}


def node_to_json(term: Node) -> JsonTerm:
    """rdflib term -> SPARQL results JSON term."""
    if isinstance(term, URIRef):
        return {"type": "uri", "value": str(term)}
    if isinstance(term, BNode):
        return {"type": "bnode", "value": str(term)}
    if isinstance(term, RdfLiteral):
        if term.language:
            return {"type": "literal", "value": str(term), "xml:lang": term.language}
        if term.datatype is not None and str(term.datatype) != XSD_STRING:
            return {"type": "literal", "value": str(term), "datatype": str(term.datatype)}
        return {"type": "literal", "value": str(term)}
    return {"type": "literal", "value": str(term)}


def _too_many(limit: int) -> QueryLimitError:
    return QueryLimitError(
        "too_many_results",
        limit,
        f"the result has more than {limit} solutions or triples (the limit); "
        "add LIMIT or narrow the query",
    )


def _timeout(limit: float | None) -> QueryLimitError:
    if limit is None:
        return QueryLimitError("cancelled", None, "the query was cancelled")
    return QueryLimitError(
        "timeout",
        limit,
        f"the query ran longer than the limit of {limit:g} s; narrow it down "
        "(add LIMIT, more specific patterns)",
    )


def result_from_json(res: dict[str, Any] | Graph, *, max_rows: int | None = None) -> QueryResult:
    """A ``QueryResult`` from ``SemanticMap.query``'s answer (results JSON or a graph).

    Raises
    ------
    QueryLimitError
        ``too_many_results``: more than ``max_rows`` solutions or triples.
    """
    if isinstance(res, Graph):
        if max_rows is not None and len(res) > max_rows:
            raise _too_many(max_rows)
        return QueryResult(
            "graph",
            triples=[(node_to_json(s), node_to_json(p), node_to_json(o)) for s, p, o in res],
        )
    if "boolean" in res:
        return QueryResult("ask", boolean=bool(res["boolean"]))
    rows = list(res.get("results", {}).get("bindings", []))
    if max_rows is not None and len(rows) > max_rows:
        raise _too_many(max_rows)
    return QueryResult("select", variables=tuple(res["head"].get("vars", [])), rows=rows)


def _drain(
    res: Any,
    deadline: float,
    max_rows: int | None,
    cancel: threading.Event | None,
    pause: Callable[[], None] | None = None,
) -> QueryResult | str:
    """Read ``res`` within the limits; the reason (a string) where a limit stopped it.

    ``pause`` is called between slices of ``PAUSE_EVERY`` solutions (it may sleep: it lets
    a control loop of the same process take the interpreter, see ``evaluate_limited``).
    """

    def stop(n: int) -> bool:
        if pause is not None and n % PAUSE_EVERY == 0:
            pause()
        return n % CHECK_EVERY == 0 and (
            (cancel is not None and cancel.is_set()) or time.monotonic() > deadline
        )

    if isinstance(res, ox.QueryBoolean):
        return QueryResult("ask", boolean=bool(res))
    if isinstance(res, ox.QuerySolutions):
        names = tuple(v.value for v in res.variables)
        rows: list[dict[str, JsonTerm]] = []
        for n, sol in enumerate(res):
            if stop(n):
                return "timeout"
            if max_rows is not None and len(rows) >= max_rows:
                return "too_many_results"
            row = {}
            for name in names:
                term = sol[name]
                if term is not None:
                    row[name] = ox_to_json(term)
            rows.append(row)
        return QueryResult("select", variables=names, rows=rows)
    triples: list[tuple[JsonTerm, JsonTerm, JsonTerm]] = []
    for n, t in enumerate(res):
        if stop(n):
            return "timeout"
        if max_rows is not None and len(triples) >= max_rows:
            return "too_many_results"
        triples.append((ox_to_json(t.subject), ox_to_json(t.predicate), ox_to_json(t.object)))
    return QueryResult("graph", triples=triples)


def evaluate_limited(
    store: ox.Store,
    sparql: str,
    *,
    timeout_s: float | None = None,
    max_rows: int | None = None,
    cancel: threading.Event | None = None,
    pause: Callable[[], None] | None = None,
) -> QueryResult:
    """Evaluate ``sparql`` on ``store``, streaming its solutions, within the limits.

    The deadline and ``cancel`` are checked every ``CHECK_EVERY`` solutions (the store's
    engine cannot be interrupted before its first solution, e.g. inside a sort).
    ``pause`` (if given) is called every ``PAUSE_EVERY`` solutions: reading solutions
    into Python holds the interpreter lock, and a service that shares its process with a
    control loop yields to the loop there (``robot_iface.service.ControlPriority``).

    Raises
    ------
    InvalidInputError
        The query is malformed (or is an update).
    QueryLimitError
        ``timeout`` / ``cancelled`` / ``too_many_results``.
    StoreError
        The store failed.
    """
    deadline = time.monotonic() + timeout_s if timeout_s is not None else float("inf")
    # pyoxigraph result iterators must be dropped on the thread that made them: no
    # exception leaves this function while ``res`` is alive (a traceback would carry it)
    problem: ArtimapError | None = None
    outcome: QueryResult | str | None = None
    try:
        res = store.query(sparql)
    except SyntaxError as exc:
        problem = InvalidInputError(f"malformed SPARQL query: {exc}")
    except (OSError, RuntimeError) as exc:
        problem = StoreError(f"query failed: {exc}")
    else:
        try:
            outcome = _drain(res, deadline, max_rows, cancel, pause)
        except (OSError, RuntimeError) as exc:
            problem = StoreError(f"query failed: {exc}")
        del res
    if problem is not None:
        raise problem
    if outcome == "too_many_results":
        raise _too_many(int(max_rows or 0))
    if outcome == "timeout":
        raise _timeout(None if cancel is not None and cancel.is_set() else timeout_s)
    assert isinstance(outcome, QueryResult)
    return outcome
