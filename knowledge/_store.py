"""Triple stores behind a ``SemanticMap``, chosen by a URL-like string.

- a directory path (default ``./artimap-data``): the embedded on-disk Oxigraph store;
- ``memory:``: an in-memory Oxigraph store (tests, scratch maps);
- ``sparql+http://HOST:PORT/PATH`` (or ``sparql+https://``): a remote SPARQL 1.1 endpoint.
  The query URL is ``http://HOST:PORT/PATH``. The update URL is given by an ``update``
  parameter (``?update=/update`` or a full URL); without one, a path ending in ``/query`` or
  ``/sparql`` maps to the same path ending in ``/update`` (Oxigraph, Fuseki), otherwise the
  query URL is used for updates too. A ``journal=DIR`` parameter makes the store
  *journaled* (``JournaledBackend``): writes are queued durably in ``DIR`` while the server
  is unreachable and replayed once, in order, when it is back; reads keep working from the
  last snapshot of the map plus the queued writes. A ``timeout=S`` parameter bounds each
  request to the server (default 30 s, the whole exchange, not each read).

Every query runs on the store's own engine (Oxigraph's or the server's), never on rdflib's.
Results come back as SPARQL 1.1 Query Results JSON terms (``{"type": ..., "value": ...}``).
"""

from __future__ import annotations

import contextlib
import http.client
import json
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import pyoxigraph as ox
from rdflib import BNode, Graph, Literal, URIRef
from rdflib.term import Node

from articulation.errors import InvalidInputError, NotFoundError, StoreError
from knowledge._journal import JournalEntry, UpdateJournal

__all__ = [
    "BINDINGS_MARKER",
    "DEFAULT_STORE",
    "JOURNAL_GRAPH",
    "Backend",
    "JournaledBackend",
    "JsonTerm",
    "OxigraphBackend",
    "Quad",
    "RemoteBackend",
    "SelectResult",
    "StoreUnavailableError",
    "open_backend",
]

#: The store used when none is given: an embedded Oxigraph store in the working directory.
DEFAULT_STORE = "./artimap-data"

XSD_STRING = "http://www.w3.org/2001/XMLSchema#string"
XSD_INTEGER = "http://www.w3.org/2001/XMLSchema#integer"
RDF_LANG_STRING = "http://www.w3.org/1999/02/22-rdf-syntax-ns#langString"

#: The named graph where a journaled store marks the journal entries the server applied.
JOURNAL_GRAPH = "https://w3id.org/artimap/graph/journal"
JOURNAL_SEQ = "https://w3id.org/artimap#journalSeq"


class StoreUnavailableError(StoreError):
    """The remote store cannot be reached now (connection refused or lost, timeout, HTTP
    502/503/504): the request may be retried later."""


#: Where a named query wants its parameters as a VALUES block on a remote store.
BINDINGS_MARKER = "#BINDINGS"

#: One RDF term in SPARQL 1.1 Query Results JSON form.
JsonTerm = dict[str, str]
#: (subject, predicate, object, graph); graph ``None`` is the default graph.
Quad = tuple[Node, Node, Node, URIRef | None]


@dataclass(frozen=True, slots=True, eq=False)
class SelectResult:
    """Result of a SELECT: variable names and one dict per solution (unbound vars absent)."""

    variables: list[str]
    rows: list[dict[str, JsonTerm]]

    def as_json(self) -> dict[str, Any]:
        """SPARQL 1.1 Query Results JSON."""
        return {"head": {"vars": self.variables}, "results": {"bindings": self.rows}}


class Backend(Protocol):
    """What a ``SemanticMap`` needs from a store."""

    url: str
    remote: bool

    def select(self, sparql: str, bindings: Mapping[str, Node] | None = None) -> SelectResult: ...
    def ask(self, sparql: str, bindings: Mapping[str, Node] | None = None) -> bool: ...
    def construct(self, sparql: str) -> Graph: ...
    def query(self, sparql: str) -> dict[str, Any] | Graph: ...
    def triples_of(self, subjects: Iterable[Node]) -> list[tuple[Node, Node, Node]]: ...
    def triples_to(
        self, objects: Iterable[Node], predicate: Node | None = None
    ) -> list[tuple[Node, Node, Node]]: ...
    def apply(self, delete: Sequence[Quad], insert: Sequence[Quad]) -> None: ...
    def update(self, sparql: str) -> None: ...
    def quads(self) -> list[Quad]: ...
    def named_graphs(self) -> list[URIRef]: ...
    def close(self) -> None: ...


# term conversion ---------------------------------------------------------------------------
def to_ox(term: Node) -> ox.NamedNode | ox.BlankNode | ox.Literal:
    """rdflib term -> pyoxigraph term."""
    try:
        return _to_ox(term)
    except ValueError as exc:
        raise InvalidInputError(f"invalid RDF term {str(term)!r}: {exc}") from exc


def _to_ox(term: Node) -> ox.NamedNode | ox.BlankNode | ox.Literal:
    if isinstance(term, URIRef):
        return ox.NamedNode(str(term))
    if isinstance(term, BNode):
        return ox.BlankNode(str(term))
    if isinstance(term, Literal):
        if term.language:
            return ox.Literal(str(term), language=term.language)
        if term.datatype is not None:
            return ox.Literal(str(term), datatype=ox.NamedNode(str(term.datatype)))
        return ox.Literal(str(term))
    raise InvalidInputError(f"cannot store RDF term of type {type(term).__name__}: {term!r}")


def from_ox(term: Any) -> Node:
    """pyoxigraph term -> rdflib term (xsd:string literals become plain literals)."""
    if isinstance(term, ox.NamedNode):
        return URIRef(term.value)
    if isinstance(term, ox.BlankNode):
        return BNode(term.value)
    if isinstance(term, ox.Literal):
        if term.language:
            return Literal(term.value, lang=term.language)
        dt = term.datatype.value
        if dt == XSD_STRING:
            return Literal(term.value)
        return Literal(term.value, datatype=URIRef(dt))
    raise StoreError(f"unsupported RDF term from the store: {term!r}")


def ox_to_json(term: Any) -> JsonTerm:
    """pyoxigraph term -> SPARQL results JSON term."""
    if isinstance(term, ox.NamedNode):
        return {"type": "uri", "value": term.value}
    if isinstance(term, ox.BlankNode):
        return {"type": "bnode", "value": term.value}
    if isinstance(term, ox.Literal):
        if term.language:
            return {"type": "literal", "value": term.value, "xml:lang": term.language}
        dt = term.datatype.value
        if dt == XSD_STRING:
            return {"type": "literal", "value": term.value}
        return {"type": "literal", "value": term.value, "datatype": dt}
    return {"type": "triple", "value": str(term)}


def json_to_node(term: JsonTerm) -> Node:
    """SPARQL results JSON term -> rdflib term."""
    kind = term["type"]
    if kind == "uri":
        return URIRef(term["value"])
    if kind == "bnode":
        return BNode(term["value"])
    if "xml:lang" in term:
        return Literal(term["value"], lang=term["xml:lang"])
    dt = term.get("datatype")
    if dt is None or dt == XSD_STRING:
        return Literal(term["value"])
    return Literal(term["value"], datatype=URIRef(dt))


_BAD_IRI_CHARS = frozenset('<>"{}|^`\\ \t\r\n')


def check_iri(iri: str) -> str:
    """``iri`` if it is an absolute IRI without characters N-Triples forbids; else raise."""
    if ":" not in iri or any(c in _BAD_IRI_CHARS or ord(c) < 0x20 for c in iri):
        raise InvalidInputError(f"not a valid absolute IRI: {iri!r}")
    return iri


def nt(term: Node) -> str:
    """N-Triples form of an rdflib term, safe to embed in SPARQL (IRIs checked, literals escaped)."""
    if isinstance(term, URIRef):
        return f"<{check_iri(str(term))}>"
    if isinstance(term, Literal):
        return str(term.n3())
    if isinstance(term, BNode):
        raise InvalidInputError("blank nodes must be skolemized before they reach a store")
    raise InvalidInputError(f"unsupported RDF term {term!r}")


#: Prefixes used when artimap writes Turtle.
TURTLE_PREFIXES = {
    "am": "https://w3id.org/artimap#",
    "prov": "http://www.w3.org/ns/prov#",
    "rdf": "http://www.w3.org/1999/02/22-rdf-syntax-ns#",
    "rdfs": "http://www.w3.org/2000/01/rdf-schema#",
    "xsd": "http://www.w3.org/2001/XMLSchema#",
    "owl": "http://www.w3.org/2002/07/owl#",
    "knowrob": "http://knowrob.org/kb/knowrob.owl#",
}


def to_turtle(graph: Graph) -> bytes:
    """Turtle of ``graph``, written by Oxigraph (lossless: rdflib's Turtle writer shortens
    xsd:double literals)."""
    triples = [
        ox.Triple(to_ox(s), to_ox(p), to_ox(o))  # type: ignore[arg-type]
        for s, p, o in graph
    ]
    triples.sort(key=str)
    out = ox.serialize(triples, format=ox.RdfFormat.TURTLE, prefixes=TURTLE_PREFIXES)
    return b"" if out is None else out


def data_block(quads: Sequence[Quad]) -> str:
    """The body of an INSERT DATA / DELETE DATA block for ``quads``."""
    default: list[str] = []
    named: dict[URIRef, list[str]] = {}
    for s, p, o, g in quads:
        line = f"{nt(s)} {nt(p)} {nt(o)} ."
        if g is None:
            default.append(line)
        else:
            named.setdefault(g, []).append(line)
    parts = ["\n".join(default)]
    for g, lines in named.items():
        parts.append(f"GRAPH {nt(g)} {{\n" + "\n".join(lines) + "\n}")
    return "\n".join(parts)


def data_update(delete: Sequence[Quad], insert: Sequence[Quad]) -> str:
    """One SPARQL update (a single transaction) deleting then inserting ground quads."""
    ops = []
    if delete:
        ops.append("DELETE DATA {\n" + data_block(delete) + "\n}")
    if insert:
        ops.append("INSERT DATA {\n" + data_block(insert) + "\n}")
    return " ;\n".join(ops)


def values_clause(bindings: Mapping[str, Node]) -> str:
    """A trailing VALUES clause binding each variable to one (escaped) term."""
    names = list(bindings)
    return (
        "\nVALUES ("
        + " ".join(f"?{n}" for n in names)
        + ") { ("
        + " ".join(nt(bindings[n]) for n in names)
        + ") }"
    )


def _check_var(name: str) -> None:
    if not name.replace("_", "a").isalnum():
        raise InvalidInputError(f"binding names must be SPARQL variable names (got {name!r})")


# embedded / in-memory Oxigraph --------------------------------------------------------------
#: Attempts (and the pause between them, seconds) of a read-only open of a store that another
#: process holds: it may be compacting, and a file listed a moment ago is then gone.
READ_ONLY_ATTEMPTS, READ_ONLY_PAUSE_S = 5, 0.2


def _open_read_only(path: Path) -> ox.Store:
    """``ox.Store.read_only``, retried while the holder's compaction races the open."""
    for attempt in range(READ_ONLY_ATTEMPTS):
        try:
            return ox.Store.read_only(str(path))
        except RuntimeError as exc:  # RocksDB: "Corruption: ... .sst" mid-compaction
            if attempt == READ_ONLY_ATTEMPTS - 1:
                raise StoreError(
                    f"cannot open the map store {path} read-only: it changed under the open "
                    f"{READ_ONLY_ATTEMPTS} times (another process is writing it): {exc}"
                ) from exc
            time.sleep(READ_ONLY_PAUSE_S)
    raise AssertionError("unreachable")  # pragma: no cover


class OxigraphBackend:
    """An Oxigraph store in this process: on disk (``path``) or in memory (``path=None``).

    The on-disk store is single-process: RocksDB holds a lock on the directory while it is
    open. A second process (or a second open in this one) gets a ``StoreError``.
    """

    remote = False

    def __init__(self, path: Path | None, *, read_only: bool = False) -> None:
        self.url = "memory:" if path is None else str(path)
        try:
            if path is None:
                self._store = ox.Store()
            elif read_only:
                self._store = _open_read_only(path)
            else:
                self._store = ox.Store(str(path))
        except StoreError:
            raise
        except OSError as exc:
            text = str(exc)
            if "lock" in text.lower():
                raise StoreError(
                    f"the map store {path} is locked by another process (the embedded store "
                    f"is single-process; stop the other user, e.g. `artimap serve`, or open "
                    f"it read-only): {text}"
                ) from exc
            raise StoreError(f"cannot open the map store {path}: {text}") from exc

    def _subst(self, bindings: Mapping[str, Node] | None) -> dict[ox.Variable, Any] | None:
        if not bindings:
            return None
        out = {}
        for name, term in bindings.items():
            _check_var(name)
            out[ox.Variable(name)] = to_ox(term)
        return out

    def _run(self, sparql: str, bindings: Mapping[str, Node] | None) -> Any:
        try:
            return self._store.query(sparql, substitutions=self._subst(bindings))
        except SyntaxError as exc:
            raise InvalidInputError(f"malformed SPARQL query: {exc}") from exc
        except OSError as exc:
            raise StoreError(f"query failed: {exc}") from exc
        except RuntimeError as exc:
            if "projection" in str(exc):
                raise InvalidInputError(
                    f"bound variables must be projected by the SELECT (SEP-0007): {exc}"
                ) from exc
            raise StoreError(f"query failed: {exc}") from exc

    def select(self, sparql: str, bindings: Mapping[str, Node] | None = None) -> SelectResult:
        res = self._run(sparql, bindings)
        if not isinstance(res, ox.QuerySolutions):
            raise InvalidInputError("expected a SELECT query")
        names = [v.value for v in res.variables]
        rows = []
        for sol in res:
            row = {}
            for name in names:
                term = sol[name]
                if term is not None:
                    row[name] = ox_to_json(term)
            rows.append(row)
        return SelectResult(names, rows)

    def ask(self, sparql: str, bindings: Mapping[str, Node] | None = None) -> bool:
        res = self._run(sparql, bindings)
        if not isinstance(res, ox.QueryBoolean):
            raise InvalidInputError("expected an ASK query")
        return bool(res)

    def construct(self, sparql: str) -> Graph:
        res = self._run(sparql, None)
        if not isinstance(res, ox.QueryTriples):
            raise InvalidInputError("expected a CONSTRUCT or DESCRIBE query")
        g = Graph()
        for t in res:
            g.add((from_ox(t.subject), from_ox(t.predicate), from_ox(t.object)))
        return g

    def query(self, sparql: str) -> dict[str, Any] | Graph:
        res = self._run(sparql, None)
        if isinstance(res, ox.QueryBoolean):
            return {"head": {}, "boolean": bool(res)}
        if isinstance(res, ox.QuerySolutions):
            data: dict[str, Any] = json.loads(
                res.serialize(format=ox.QueryResultsFormat.JSON) or b"{}"
            )
            return data
        g = Graph()
        for t in res:
            g.add((from_ox(t.subject), from_ox(t.predicate), from_ox(t.object)))
        return g

    def triples_of(self, subjects: Iterable[Node]) -> list[tuple[Node, Node, Node]]:
        out: list[tuple[Node, Node, Node]] = []
        dg = ox.DefaultGraph()
        for s in subjects:
            if not isinstance(s, URIRef | BNode):
                continue
            for q in self._store.quads_for_pattern(to_ox(s), None, None, dg):  # type: ignore[arg-type]
                out.append((s, from_ox(q.predicate), from_ox(q.object)))
        return out

    def triples_to(
        self, objects: Iterable[Node], predicate: Node | None = None
    ) -> list[tuple[Node, Node, Node]]:
        out: list[tuple[Node, Node, Node]] = []
        dg = ox.DefaultGraph()
        p = None if predicate is None else to_ox(predicate)
        for o in objects:
            for q in self._store.quads_for_pattern(None, p, to_ox(o), dg):  # type: ignore[arg-type]
                out.append((from_ox(q.subject), from_ox(q.predicate), o))
        return out

    def apply(self, delete: Sequence[Quad], insert: Sequence[Quad]) -> None:
        if not delete and not insert:
            return
        try:
            if not delete:
                self._store.extend(_ox_quads(insert))
            else:
                self._store.update(data_update(delete, insert))
        except (OSError, RuntimeError) as exc:  # RuntimeError: a read-only store
            raise StoreError(f"write to the map store failed: {exc}") from exc

    def update(self, sparql: str) -> None:
        try:
            self._store.update(sparql)
        except SyntaxError as exc:
            raise InvalidInputError(f"malformed SPARQL update: {exc}") from exc
        except (OSError, RuntimeError) as exc:
            raise StoreError(f"update failed: {exc}") from exc

    def quads(self) -> list[Quad]:
        out: list[Quad] = []
        for q in self._store:
            g = q.graph_name
            out.append(
                (
                    from_ox(q.subject),
                    from_ox(q.predicate),
                    from_ox(q.object),
                    None if isinstance(g, ox.DefaultGraph) else URIRef(g.value),
                )
            )
        return out

    def load_default(self, data: bytes, fmt: ox.RdfFormat) -> None:
        """Bulk-load a serialization into the default graph (no validation; benchmarks)."""
        self._store.load(data, format=fmt)

    def named_graphs(self) -> list[URIRef]:
        return [URIRef(g.value) for g in self._store.named_graphs() if isinstance(g, ox.NamedNode)]

    def close(self) -> None:
        store = getattr(self, "_store", None)
        if store is not None:
            # read-only and in-memory stores have nothing to flush
            with contextlib.suppress(OSError, RuntimeError):
                store.flush()
            del self._store


def _ox_quads(quads: Sequence[Quad]) -> list[ox.Quad]:
    out = []
    for s, p, o, g in quads:
        out.append(
            ox.Quad(
                to_ox(s),  # type: ignore[arg-type]
                to_ox(p),  # type: ignore[arg-type]
                to_ox(o),
                ox.DefaultGraph() if g is None else ox.NamedNode(str(g)),
            )
        )
    return out


# remote SPARQL 1.1 endpoint -----------------------------------------------------------------
class RemoteBackend:
    """A SPARQL 1.1 Protocol endpoint (query URL + update URL), spoken over plain HTTP."""

    remote = True

    def __init__(
        self,
        query_url: str,
        update_url: str,
        *,
        timeout_s: float = 30.0,
        max_response_bytes: int = 256 * 1024 * 1024,
    ) -> None:
        self.url = f"sparql+{query_url}"
        self.query_url = query_url
        self.update_url = update_url
        self.timeout_s = timeout_s
        self.max_response_bytes = max_response_bytes

    def _post(
        self, url: str, body: str, content_type: str, accept: str, *, query: bool = False
    ) -> tuple[str, bytes]:
        """POST ``body``; (content type, response body).

        The whole exchange is bounded by ``timeout_s`` (not only each socket read) and the
        answer by ``max_response_bytes``: a query too heavy for the server cannot hold the
        caller (e.g. a service's worker slot) for longer; the connection is closed, which
        ends the server's streaming of the answer.
        """
        req = urllib.request.Request(
            url,
            data=body.encode("utf-8"),
            headers={"Content-Type": content_type, "Accept": accept},
            method="POST",
        )
        deadline = time.monotonic() + self.timeout_s
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                chunks: list[bytes] = []
                size = 0
                while True:
                    chunk = resp.read(1 << 16)
                    if not chunk:
                        break
                    chunks.append(chunk)
                    size += len(chunk)
                    if size > self.max_response_bytes:
                        raise StoreError(
                            f"the answer of the SPARQL endpoint {url} is larger than "
                            f"{self.max_response_bytes} bytes; narrow the query (add LIMIT)"
                        )
                    if time.monotonic() > deadline:
                        raise TimeoutError
                return resp.headers.get("Content-Type", ""), b"".join(chunks)
        except urllib.error.HTTPError as exc:
            detail = exc.read().decode("utf-8", "replace").strip().splitlines()
            msg = detail[0] if detail else exc.reason
            if exc.code == 400:
                raise InvalidInputError(f"the SPARQL endpoint rejected the request: {msg}") from exc
            if exc.code in (502, 503, 504):
                raise StoreUnavailableError(
                    f"SPARQL endpoint {url} is unavailable (HTTP {exc.code}): {msg}"
                ) from exc
            raise StoreError(f"SPARQL endpoint {url} answered HTTP {exc.code}: {msg}") from exc
        except TimeoutError as exc:
            if query:  # the server is there but the query is too heavy: not an outage
                raise StoreError(
                    f"the SPARQL endpoint {url} did not answer the query within "
                    f"{self.timeout_s:g} s; narrow the query (add LIMIT)"
                ) from exc
            raise StoreUnavailableError(
                f"the SPARQL endpoint {url} did not answer within {self.timeout_s:g} s"
            ) from exc
        except (urllib.error.URLError, OSError, http.client.HTTPException) as exc:
            reason = getattr(exc, "reason", exc)
            if query and isinstance(reason, TimeoutError):
                raise StoreError(
                    f"the SPARQL endpoint {url} did not answer the query within "
                    f"{self.timeout_s:g} s: {reason}"
                ) from exc
            raise StoreUnavailableError(
                f"cannot reach the SPARQL endpoint {url}: {reason}"
            ) from exc

    def _query(self, sparql: str, accept: str) -> tuple[str, bytes]:
        return self._post(self.query_url, sparql, "application/sparql-query", accept, query=True)

    def _bound(self, sparql: str, bindings: Mapping[str, Node] | None) -> str:
        if not bindings:
            return sparql
        for name in bindings:
            _check_var(name)
        # The SPARQL protocol has no parameters: bindings travel as a VALUES block of
        # escaped RDF terms (IRIs checked by nt()), placed where the query marks it.
        if BINDINGS_MARKER in sparql:
            return sparql.replace(BINDINGS_MARKER, values_clause(bindings), 1)
        return sparql + values_clause(bindings)

    def select(self, sparql: str, bindings: Mapping[str, Node] | None = None) -> SelectResult:
        """SELECT; ``bindings`` go into the query's ``#BINDINGS`` marker or a trailing VALUES."""
        _, body = self._query(self._bound(sparql, bindings), "application/sparql-results+json")
        data = json.loads(body)
        if "results" not in data:
            raise InvalidInputError("expected a SELECT query")
        return SelectResult(list(data["head"].get("vars", [])), list(data["results"]["bindings"]))

    def ask(self, sparql: str, bindings: Mapping[str, Node] | None = None) -> bool:
        _, body = self._query(self._bound(sparql, bindings), "application/sparql-results+json")
        data = json.loads(body)
        if "boolean" not in data:
            raise InvalidInputError("expected an ASK query")
        return bool(data["boolean"])

    def construct(self, sparql: str) -> Graph:
        _, body = self._query(sparql, "application/n-triples")
        return Graph().parse(data=body.decode("utf-8"), format="nt")

    def query(self, sparql: str) -> dict[str, Any] | Graph:
        ctype, body = self._query(
            sparql, "application/sparql-results+json, application/n-triples;q=0.9"
        )
        if "n-triples" in ctype:
            return Graph().parse(data=body.decode("utf-8"), format="nt")
        data: dict[str, Any] = json.loads(body)
        return data

    def triples_of(self, subjects: Iterable[Node]) -> list[tuple[Node, Node, Node]]:
        subs = [s for s in subjects if isinstance(s, URIRef)]
        if not subs:
            return []
        q = "SELECT ?s ?p ?o WHERE { VALUES ?s { " + " ".join(nt(s) for s in subs) + " } ?s ?p ?o }"
        res = self.select(q)
        return [
            (json_to_node(r["s"]), json_to_node(r["p"]), json_to_node(r["o"])) for r in res.rows
        ]

    def triples_to(
        self, objects: Iterable[Node], predicate: Node | None = None
    ) -> list[tuple[Node, Node, Node]]:
        objs = [o for o in objects if isinstance(o, URIRef)]
        if not objs:
            return []
        pred = "?p" if predicate is None else nt(predicate)
        q = (
            "SELECT ?s ?p ?o WHERE { VALUES ?o { "
            + " ".join(nt(o) for o in objs)
            + " } ?s "
            + pred
            + " ?o }"
        )
        rows = self.select(q).rows
        p_node = predicate
        return [
            (
                json_to_node(r["s"]),
                json_to_node(r["p"]) if p_node is None else p_node,
                json_to_node(r["o"]),
            )
            for r in rows
        ]

    def apply(self, delete: Sequence[Quad], insert: Sequence[Quad]) -> None:
        if delete or insert:
            self.update(data_update(delete, insert))

    def update(self, sparql: str) -> None:
        self._post(self.update_url, sparql, "application/sparql-update", "*/*")

    def quads(self) -> list[Quad]:
        q = "SELECT ?s ?p ?o ?g WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } }"
        out: list[Quad] = []
        for r in self.select(q).rows:
            g = r.get("g")
            out.append(
                (
                    json_to_node(r["s"]),
                    json_to_node(r["p"]),
                    json_to_node(r["o"]),
                    None if g is None else URIRef(g["value"]),
                )
            )
        return out

    def named_graphs(self) -> list[URIRef]:
        rows = self.select("SELECT DISTINCT ?g WHERE { GRAPH ?g { ?s ?p ?o } }").rows
        return [URIRef(r["g"]["value"]) for r in rows]

    def close(self) -> None:
        pass


# a remote store behind a durable journal --------------------------------------------------
class JournaledBackend:
    """A remote SPARQL store whose writes survive the server being down.

    Every write is appended to an ``UpdateJournal`` (fsync'ed) and then sent; while the
    server is unreachable writes stay queued (the write still returns: it is durable) and
    are replayed in order, each once, when the server is back (by the next write, by
    ``flush``, or by a background thread every ``retry_s`` seconds). Each entry is sent
    together with a marker triple in ``JOURNAL_GRAPH`` in the same server transaction, and
    an entry whose outcome is unknown (a crash or a lost reply after sending) is re-sent
    only if its marker is absent: nothing is lost and nothing is applied twice. Markers are
    removed once the journal no longer needs them.

    Reads go to the server while it answers and nothing is queued. Otherwise they are
    answered from a local copy: the map as last read from the server (kept in the journal
    directory as ``snapshot.nq``, so a restart while the server is down still has it) plus
    the queued writes. After a replay the local copy is refreshed from the server.

    Parameters
    ----------
    remote : the server.
    journal : the journal directory (one per process using the store).
    retry_s : period of the background replay (0: no thread).
    offline_s : after a failed read, how long reads go to the local copy before the
        server is tried again.

    Raises
    ------
    StoreError
        The server is unreachable and there is no snapshot to start from, or the journal
        directory is in use or damaged.
    """

    remote = True

    def __init__(
        self,
        remote: RemoteBackend,
        journal: str | Path,
        *,
        retry_s: float = 2.0,
        offline_s: float = 1.0,
    ) -> None:
        self._remote = remote
        self.url = remote.url
        self.journal = UpdateJournal(journal)
        self._offline_s = offline_s
        self._offline_until = 0.0
        self._lock = threading.RLock()
        self._unsure: set[int] = {e.seq for e in self.journal.pending()}  # sent before?
        self._sent = 1  # sweep markers a crashed run may have left
        self._behind = bool(self._unsure)
        self._local = OxigraphBackend(None)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        try:
            if not self._try_flush():
                snap = self.journal.load_snapshot()
                if snap is None:
                    raise StoreUnavailableError(
                        f"the SPARQL endpoint {remote.query_url} is unreachable and the "
                        f"journal {journal} holds no snapshot of the map to start from"
                    )
                data, seq = snap
                self._local._store.load(data, format=ox.RdfFormat.N_QUADS)
                for entry in self.journal.pending():
                    if entry.seq <= seq:
                        continue  # already in the snapshot
                    with contextlib.suppress(InvalidInputError, StoreError):
                        self._local.update(entry.update)
        except BaseException:
            self.journal.close()
            raise
        if retry_s > 0:
            self._thread = threading.Thread(
                target=self._retry_loop, args=(retry_s,), name="journal-replay", daemon=True
            )
            self._thread.start()

    # state ----------------------------------------------------------------------------------
    @property
    def online(self) -> bool:
        """Whether the server answered last time and nothing is queued."""
        return not self.journal.has_pending() and time.monotonic() >= self._offline_until

    def pending(self) -> list[JournalEntry]:
        """The writes waiting for the server, in order."""
        return self.journal.pending()

    # replay ---------------------------------------------------------------------------------
    def _marker(self, entry: JournalEntry) -> str:
        return f"{self._marker_base}{entry.id}"

    @property
    def _marker_base(self) -> str:
        return f"https://w3id.org/artimap/journal/{self.journal.id}/"

    def _send(self, entry: JournalEntry) -> None:
        marker = self._marker(entry)
        if entry.seq in self._unsure:
            applied = self._remote.ask(f"ASK {{ GRAPH <{JOURNAL_GRAPH}> {{ <{marker}> ?p ?o }} }}")
            if applied:
                self._unsure.discard(entry.seq)
                self._sent += 1
                return
        self._unsure.add(entry.seq)  # from here on the server may hold it
        text = entry.update.rstrip().rstrip(";")
        self._remote.update(
            f"{text}\n;\nINSERT DATA {{ GRAPH <{JOURNAL_GRAPH}> "
            f'{{ <{marker}> <{JOURNAL_SEQ}> "{entry.seq}"^^<{XSD_INTEGER}> }} }}'
        )
        self._unsure.discard(entry.seq)
        self._sent += 1

    def _try_flush(self, *, settle: bool = False) -> bool:
        """Send what is queued. Whether the server is reachable and the journal empty.

        After a catch-up (entries had waited) the local copy is refreshed from the server;
        the markers of sent entries are removed and the file compacted in batches (and
        with ``settle``)."""
        with self._lock:
            try:
                self.journal.replay(
                    self._send, unavailable=StoreUnavailableError, refused=InvalidInputError
                )
            except StoreError:
                self._behind = True
                return False
            if self.journal.has_pending():
                if not self._behind:
                    self._behind = True
                    self._save_local()  # a restart while the server is down starts here
                self._offline_until = time.monotonic() + self._offline_s
                return False
            try:
                if self._sent and (settle or self._behind or self._sent >= 100):
                    self._drop_markers()
                    self.journal.compact()
                if self._behind or not self._local_loaded:
                    self._refresh()
            except StoreUnavailableError:
                self._offline_until = time.monotonic() + self._offline_s
                return False
            self._behind = False
            self._offline_until = 0.0
            return True

    _local_loaded = False
    _behind = False

    def _drop_markers(self) -> None:
        """Remove this journal's markers: with nothing pending, none is needed (markers of
        other journals, i.e. other robots, are left alone)."""
        self._remote.update(
            f"DELETE {{ GRAPH <{JOURNAL_GRAPH}> {{ ?m ?p ?o }} }} WHERE {{ GRAPH <{JOURNAL_GRAPH}> "
            f'{{ ?m ?p ?o }} FILTER(STRSTARTS(STR(?m), "{self._marker_base}")) }}'
        )
        self._sent = 0

    def _refresh(self) -> None:
        """Replace the local copy by the server's map and keep it as the snapshot."""
        local = OxigraphBackend(None)
        local.apply([], self._remote.quads())
        self._local = local
        self._local_loaded = True
        self._save_local()

    def _save_local(self) -> None:
        """Keep the local copy (with every entry appended so far) as the snapshot."""
        data = self._local._store.dump(format=ox.RdfFormat.N_QUADS) or b""
        self.journal.save_snapshot(data, self.journal.last_seq)

    def flush(self) -> bool:
        """Send the queued writes now; whether none is left (the server was reachable)."""
        return self._try_flush()

    def _retry_loop(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            if self.journal.has_pending():
                with contextlib.suppress(StoreError):
                    self._try_flush()

    # reads ----------------------------------------------------------------------------------
    def _read(self, name: str, *args: Any) -> Any:
        if self.online:
            try:
                return getattr(self._remote, name)(*args)
            except StoreUnavailableError:
                self._offline_until = time.monotonic() + self._offline_s
        return getattr(self._local, name)(*args)

    def select(self, sparql: str, bindings: Mapping[str, Node] | None = None) -> SelectResult:
        result: SelectResult = self._read("select", sparql, bindings)
        return result

    def ask(self, sparql: str, bindings: Mapping[str, Node] | None = None) -> bool:
        return bool(self._read("ask", sparql, bindings))

    def construct(self, sparql: str) -> Graph:
        result: Graph = self._read("construct", sparql)
        return result

    def query(self, sparql: str) -> dict[str, Any] | Graph:
        result: dict[str, Any] | Graph = self._read("query", sparql)
        return result

    def triples_of(self, subjects: Iterable[Node]) -> list[tuple[Node, Node, Node]]:
        result: list[tuple[Node, Node, Node]] = self._read("triples_of", list(subjects))
        return result

    def triples_to(
        self, objects: Iterable[Node], predicate: Node | None = None
    ) -> list[tuple[Node, Node, Node]]:
        result: list[tuple[Node, Node, Node]] = self._read("triples_to", list(objects), predicate)
        return result

    def quads(self) -> list[Quad]:
        result: list[Quad] = self._read("quads")
        return result

    def named_graphs(self) -> list[URIRef]:
        result: list[URIRef] = self._read("named_graphs")
        return [g for g in result if str(g) != JOURNAL_GRAPH]

    # writes ---------------------------------------------------------------------------------
    def apply(self, delete: Sequence[Quad], insert: Sequence[Quad]) -> None:
        if delete or insert:
            self.update(data_update(delete, insert))

    def update(self, sparql: str) -> None:
        """Queue ``sparql`` durably, apply it to the local copy and try to send it.

        Returns once the update is on disk in the journal, whether or not the server could
        be reached. Raises ``InvalidInputError`` if the update is malformed (nothing is
        queued) or if the server refused it right away (it is marked rejected).
        """
        with self._lock:
            self._local.update(sparql)  # a malformed update fails here, before queueing
            entry = self.journal.append(sparql)
            self._try_flush()
        for rejected, message in self.journal.rejected():
            if rejected.seq == entry.seq:
                raise InvalidInputError(f"the SPARQL endpoint refused the update: {message}")

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=30)
        with self._lock:
            with contextlib.suppress(StoreError):
                if self._try_flush(settle=True):
                    self._refresh()  # the freshest copy for the next start
                else:
                    self._save_local()
            self.journal.close()
            self._local.close()


def _remote_urls(spec: str) -> tuple[str, str]:
    rest = spec[len("sparql+") :]
    parts = urllib.parse.urlsplit(rest)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise InvalidInputError(
            "a remote store must look like sparql+http://HOST:PORT/PATH[?update=URL]"
            f"[&journal=DIR] (got {spec!r})"
        )
    params = urllib.parse.parse_qs(parts.query)
    query_url = urllib.parse.urlunsplit((parts.scheme, parts.netloc, parts.path, "", ""))
    if "update" in params:
        update_url = urllib.parse.urljoin(query_url, params["update"][0])
    else:
        path = parts.path
        for suffix in ("/query", "/sparql"):
            if path.endswith(suffix):
                path = path[: -len(suffix)] + "/update"
                break
        update_url = urllib.parse.urlunsplit((parts.scheme, parts.netloc, path, "", ""))
    return query_url, update_url


def open_backend(spec: str, *, create: bool = True, read_only: bool = False) -> Backend:
    """Open the store named by ``spec`` (see the module docstring for the forms).

    Raises
    ------
    InvalidInputError
        An unknown store form (e.g. ``ftp://...``).
    NotFoundError
        ``create=False`` and the on-disk store does not exist.
    StoreError
        The store cannot be opened (locked, corrupt, unreachable).
    """
    if spec == "memory:":
        return OxigraphBackend(None)
    if spec.startswith("sparql+"):
        q, u = _remote_urls(spec)
        params = urllib.parse.parse_qs(urllib.parse.urlsplit(spec).query)
        timeout = params.get("timeout", ["30"])[0]
        try:
            timeout_s = float(timeout)
        except ValueError:
            timeout_s = float("nan")
        if not timeout_s > 0 or timeout_s == float("inf"):
            raise InvalidInputError(
                f"the timeout of a remote store is a number of seconds > 0 (got {timeout!r})"
            )
        remote = RemoteBackend(q, u, timeout_s=timeout_s)
        if params.get("journal"):
            return JournaledBackend(remote, params["journal"][0])
        return remote
    if "://" in spec or (":" in spec and not Path(spec).drive and not spec.startswith(".")):
        raise InvalidInputError(
            f"unknown store {spec!r}: use a directory path, 'memory:' or "
            "'sparql+http://HOST:PORT/PATH[?update=URL]'"
        )
    path = Path(spec)
    if path.exists() and not path.is_dir():
        raise InvalidInputError(f"the map store {spec!r} is a file, not a directory")
    if not create and not path.is_dir():
        raise NotFoundError(f"no map at {spec!r} (create one with `artimap map init --map {spec}`)")
    return OxigraphBackend(path, read_only=read_only)
