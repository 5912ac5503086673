"""``artimap map ...`` and ``artimap query``: the semantic map from the command line.

- ``artimap map init|import FILE...|export FILE|validate|stats [--json]``
- ``artimap query 'SPARQL' [--format json|table|csv]``

All take ``--map STORE``: a directory (the embedded store, default ``./artimap-data``),
``memory:`` or ``sparql+http://HOST:PORT/query[?update=URL]``. Errors (malformed SPARQL, a
missing map, an unknown store, an unparsable file) are one line on stderr and exit code 2,
with the map unchanged.
"""

from __future__ import annotations

import argparse
import csv
import functools
import io
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rdflib import Graph

from articulation.errors import ArtimapError, StoreError
from knowledge import DEFAULT_STORE, SemanticMap, parse_rdf_file, to_turtle

__all__ = ["register"]

Handler = Callable[[argparse.Namespace], int]


def _one_line(handler: Handler) -> Handler:
    """Errors leave as one line (the CLI prints ``str(exc)`` on one stderr line)."""

    @functools.wraps(handler)
    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except ArtimapError as exc:
            text = " ".join(str(exc).split())
            raise type(exc)(text) from exc

    return run


def _add_map_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--map",
        default=DEFAULT_STORE,
        metavar="STORE",
        help=(
            "the map: a directory (embedded store), 'memory:' or "
            f"'sparql+http://HOST:PORT/query[?update=URL]' (default {DEFAULT_STORE})"
        ),
    )


def register(subparsers: Any) -> None:
    """Add the ``map`` command group and the ``query`` command."""
    mp = subparsers.add_parser("map", help="create, import, export, validate the semantic map")
    msub = mp.add_subparsers(dest="map_command", metavar="ACTION", required=True)

    p = msub.add_parser("init", help="create the map (writes the ontology); idempotent")
    _add_map_option(p)
    p.set_defaults(handler=_one_line(run_init))

    p = msub.add_parser(
        "import",
        help="import RDF files (Turtle, N-Triples, RDF/XML/OWL; KnowRob 1 maps are mapped)",
    )
    p.add_argument("files", nargs="+", metavar="FILE")
    p.add_argument(
        "--format", choices=["turtle", "nt", "xml"], default=None, help="default: from suffix"
    )
    _add_map_option(p)
    p.set_defaults(handler=_one_line(run_import))

    p = msub.add_parser("export", help="write the map as Turtle")
    p.add_argument("file", metavar="FILE")
    _add_map_option(p)
    p.set_defaults(handler=_one_line(run_export))

    p = msub.add_parser("validate", help="check the whole map against the SHACL shapes")
    _add_map_option(p)
    p.set_defaults(handler=_one_line(run_validate))

    p = msub.add_parser("stats", help="counts of objects, handles, models, episodes")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _add_map_option(p)
    p.set_defaults(handler=_one_line(run_stats))

    q = subparsers.add_parser(
        "query",
        help="run a SPARQL query on the map",
        description=(
            "Run a SPARQL 1.1 query (SELECT, ASK, CONSTRUCT, DESCRIBE) and print SPARQL 1.1 "
            "Query Results JSON (CONSTRUCT/DESCRIBE: Turtle)."
        ),
    )
    q.add_argument("sparql", metavar="SPARQL")
    q.add_argument("--format", choices=["json", "table", "csv"], default="json")
    _add_map_option(q)
    q.set_defaults(handler=_one_line(run_query))


def _open_existing(store: str, *, write: bool) -> SemanticMap:
    """Open an existing map; read commands fall back to read-only if another process
    holds the embedded store."""
    try:
        return SemanticMap.open(store, create=False, agent="artimap-cli")
    except StoreError as exc:
        if write or "locked" not in str(exc):
            raise
        print(f"artimap: note: {store} is in use; reading it read-only", file=sys.stderr)
        return SemanticMap.open(store, create=False, read_only=True, agent="artimap-cli")


def run_init(args: argparse.Namespace) -> int:
    """Handler of ``artimap map init``."""
    with SemanticMap.open(args.map, create=True, agent="artimap-cli") as smap:
        stats = smap.stats()
    print(f"map ready at {args.map} ({stats['objects']} objects, {stats['triples']} triples)")
    return 0


def run_import(args: argparse.Namespace) -> int:
    """Handler of ``artimap map import``: every file is parsed before anything is written."""
    files = [Path(f) for f in args.files]
    for f in files:
        parse_rdf_file(f, args.format)
    with _open_existing(args.map, write=True) as smap:
        for f in files:
            r = smap.import_file(f, format=args.format)
            where = f"named graph <{r.graph}>" if r.graph else "the map"
            extra = (
                f"; KnowRob map: {r.objects} objects, {r.handles} handles, {r.models} models"
                if r.knowrob
                else ""
            )
            print(f"imported {f}: {r.triples} triples into {where}{extra}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    """Handler of ``artimap map export``."""
    with _open_existing(args.map, write=False) as smap:
        n = smap.export(args.file)
    print(f"exported {n} triples to {args.file}")
    return 0


def run_validate(args: argparse.Namespace) -> int:
    """Handler of ``artimap map validate``: exit 0 if the map conforms, 1 if not."""
    import time

    start = time.monotonic()

    def progress(line: str) -> None:  # phases of a long run, on stderr (stdout stays the report)
        print(f"validate [{time.monotonic() - start:6.1f} s] {line}", file=sys.stderr, flush=True)

    with _open_existing(args.map, write=False) as smap:
        violations = smap.validate(progress=progress)
    if not violations:
        print("the map conforms to the artimap shapes")
        return 0
    for v in violations:
        print(str(v))
    print(f"{len(violations)} violation(s)", file=sys.stderr)
    return 1


def run_stats(args: argparse.Namespace) -> int:
    """Handler of ``artimap map stats``."""
    with _open_existing(args.map, write=False) as smap:
        stats = smap.stats()
    if args.json:
        print(json.dumps(stats, sort_keys=True))
        return 0
    for key, value in stats.items():
        if isinstance(value, dict):
            value = ", ".join(f"{k} {v}" for k, v in value.items()) or "-"
        elif isinstance(value, list):
            value = ", ".join(value) or "-"
        print(f"{key}: {value}")
    return 0


def _cell(term: dict[str, str] | None) -> str:
    return "" if term is None else term["value"]


def run_query(args: argparse.Namespace) -> int:
    """Handler of ``artimap query``."""
    with _open_existing(args.map, write=False) as smap:
        result = smap.query(args.sparql)
    if isinstance(result, Graph):
        sys.stdout.write(to_turtle(result).decode("utf-8"))
        return 0
    if args.format == "json":
        print(json.dumps(result))
        return 0
    if "boolean" in result:
        print("true" if result["boolean"] else "false")
        return 0
    names: list[str] = result["head"]["vars"]
    rows = [[_cell(b.get(n)) for n in names] for b in result["results"]["bindings"]]
    if args.format == "csv":
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\r\n")
        writer.writerow(names)
        writer.writerows(rows)
        sys.stdout.write(buf.getvalue())
        return 0
    widths = [max([len(n), *(len(r[i]) for r in rows)]) for i, n in enumerate(names)]
    print(" | ".join(n.ljust(w) for n, w in zip(names, widths, strict=True)))
    print("-+-".join("-" * w for w in widths))
    for r in rows:
        print(" | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    print(f"({len(rows)} row{'s' if len(rows) != 1 else ''})")
    return 0
