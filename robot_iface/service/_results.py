"""SPARQL 1.1 result serializations (JSON, XML, CSV, TSV) and RDF graph formats.

Results are ``knowledge.QueryResult`` values holding SPARQL 1.1 Query Results JSON terms
(``{"type": ..., "value": ...}``, converted by knowledge), so that local (Oxigraph) and remote
(SPARQL endpoint) results are written by the same code.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from xml.sax.saxutils import escape, quoteattr

import pyoxigraph as ox

from knowledge import QueryResult

__all__ = [
    "GRAPH_FORMATS",
    "RESULT_FORMATS",
    "QueryAnswer",
    "negotiate",
    "serialize_answer",
]

JsonTerm = dict[str, str]

#: Media types for SELECT / ASK results, the first one is the default.
RESULT_FORMATS: tuple[str, ...] = (
    "application/sparql-results+json",
    "application/sparql-results+xml",
    "text/csv",
    "text/tab-separated-values",
)
#: Media types for CONSTRUCT / DESCRIBE results, the first one is the default.
GRAPH_FORMATS: tuple[str, ...] = (
    "text/turtle",
    "application/n-triples",
    "application/rdf+xml",
)
_ALIASES = {
    "application/json": "application/sparql-results+json",
    "application/xml": "application/sparql-results+xml",
    "text/xml": "application/sparql-results+xml",
    "text/plain": "application/n-triples",
    "application/x-turtle": "text/turtle",
}


#: The result of one query (``knowledge.QueryResult``: rows, a boolean or triples as JSON
#: terms); the service's name for it.
QueryAnswer = QueryResult


def _media_ranges(accept: str | None) -> list[tuple[str, float]]:
    out: list[tuple[str, float]] = []
    for part in (accept or "*/*").split(","):
        bits = [b.strip() for b in part.split(";")]
        media = bits[0].lower()
        if not media:
            continue
        q = 1.0
        for b in bits[1:]:
            if b.startswith("q="):
                try:
                    q = float(b[2:])
                except ValueError:
                    q = 0.0
        out.append((_ALIASES.get(media, media), q))
    # stable: higher q first, more specific first within the same q
    out.sort(key=lambda mq: (-mq[1], mq[0].count("*")))
    return out


def negotiate(accept: str | None, offered: Sequence[str]) -> str | None:
    """The offered media type that ``accept`` (an HTTP Accept header) prefers; None if none."""
    for media, q in _media_ranges(accept):
        if q <= 0:
            continue
        if media == "*/*":
            return offered[0]
        if media.endswith("/*"):
            major = media[:-1]
            for o in offered:
                if o.startswith(major):
                    return o
            continue
        if media in offered:
            return media
    return None


def _nt_term(t: JsonTerm) -> str:
    kind = t["type"]
    if kind == "uri":
        return f"<{t['value']}>"
    if kind == "bnode":
        return f"_:{t['value']}"
    if kind == "triple":
        return t["value"]
    value = (
        t["value"]
        .replace("\\", "\\\\")
        .replace('"', '\\"')
        .replace("\n", "\\n")
        .replace("\r", "\\r")
        .replace("\t", "\\t")
    )
    if "xml:lang" in t:
        return f'"{value}"@{t["xml:lang"]}'
    if "datatype" in t:
        return f'"{value}"^^<{t["datatype"]}>'
    return f'"{value}"'


def _csv_field(t: JsonTerm | None) -> str:
    if t is None:
        return ""
    value = f"_:{t['value']}" if t["type"] == "bnode" else t["value"]
    if any(c in value for c in ',"\r\n'):
        return '"' + value.replace('"', '""') + '"'
    return value


def _xml_term(t: JsonTerm) -> str:
    kind = t["type"]
    if kind == "uri":
        return f"<uri>{escape(t['value'])}</uri>"
    if kind == "bnode":
        return f"<bnode>{escape(t['value'])}</bnode>"
    if kind == "triple":
        return f"<literal>{escape(t['value'])}</literal>"
    attrs = ""
    if "xml:lang" in t:
        attrs = f" xml:lang={quoteattr(t['xml:lang'])}"
    elif "datatype" in t:
        attrs = f" datatype={quoteattr(t['datatype'])}"
    return f"<literal{attrs}>{escape(t['value'])}</literal>"


def _xml(answer: QueryAnswer) -> str:
    lines = [
        '<?xml version="1.0"?>',
        '<sparql xmlns="http://www.w3.org/2005/sparql-results#">',
        "<head>",
    ]
    for v in answer.variables:
        lines.append(f"<variable name={quoteattr(v)}/>")
    lines.append("</head>")
    if answer.form == "ask":
        lines.append(f"<boolean>{'true' if answer.boolean else 'false'}</boolean>")
    else:
        lines.append("<results>")
        for row in answer.rows:
            lines.append("<result>")
            for name, term in row.items():
                lines.append(f"<binding name={quoteattr(name)}>{_xml_term(term)}</binding>")
            lines.append("</result>")
        lines.append("</results>")
    lines.append("</sparql>")
    return "\n".join(lines) + "\n"


def _graph_nt(answer: QueryAnswer) -> str:
    return "".join(f"{_nt_term(s)} {_nt_term(p)} {_nt_term(o)} .\n" for s, p, o in answer.triples)


def serialize_answer(answer: QueryAnswer, media: str) -> bytes:
    """``answer`` in the media type ``media`` (one of RESULT_FORMATS or GRAPH_FORMATS)."""
    if answer.form == "graph":
        nt = _graph_nt(answer)
        if media == "application/n-triples":
            return nt.encode("utf-8")
        fmt = ox.RdfFormat.TURTLE if media == "text/turtle" else ox.RdfFormat.RDF_XML
        triples = ox.parse(nt.encode("utf-8"), format=ox.RdfFormat.N_TRIPLES)
        out = ox.serialize(
            (ox.Triple(q.subject, q.predicate, q.object) for q in triples), format=fmt
        )
        return out if isinstance(out, bytes) else b""
    if media == "application/sparql-results+json":
        return json.dumps(answer.as_json(), ensure_ascii=False).encode("utf-8")
    if media == "application/sparql-results+xml":
        return _xml(answer).encode("utf-8")
    if answer.form == "ask":
        # CSV/TSV have no boolean form; write the answer as a one-cell table
        text = "true" if answer.boolean else "false"
        return (
            ("_askResult\r\n" if media == "text/csv" else "?_askResult\n") + text + "\n"
        ).encode()
    if media == "text/csv":
        lines = [",".join(answer.variables)]
        for row in answer.rows:
            lines.append(",".join(_csv_field(row.get(v)) for v in answer.variables))
        return ("\r\n".join(lines) + "\r\n").encode("utf-8")
    lines = ["\t".join(f"?{v}" for v in answer.variables)]
    for row in answer.rows:
        lines.append("\t".join(_nt_term(row[v]) if v in row else "" for v in answer.variables))
    return ("\n".join(lines) + "\n").encode("utf-8")
