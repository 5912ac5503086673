"""Map-change events: which objects a committed write touched, and how.

``watch_map`` subscribes to the map's changes (``SemanticMap.subscribe``: the changed
subjects after every committed write) and classifies the changed nodes with one SPARQL
query.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterable
from typing import Any

from rdflib import URIRef

from knowledge import ARTIMAP, SemanticMap

__all__ = ["classify_changes", "watch_map"]

_AM = {
    name: f"<{getattr(ARTIMAP, name)}>"
    for name in (
        "ArticulatedObject",
        "ArticulationModel",
        "Episode",
        "Handle",
        "modelOf",
        "actedOn",
        "hasHandle",
        "modelSource",
    )
}
_CLASSIFY = (
    "SELECT ?node ?kind ?object ?source WHERE { VALUES ?node { @VALUES@ } "
    + "{ ?node a "
    + _AM["ArticulatedObject"]
    + ' . BIND("object_written" AS ?kind) BIND(?node AS ?object) } '
    + "UNION { ?node a "
    + _AM["ArticulationModel"]
    + " ; "
    + _AM["modelOf"]
    + " ?object . OPTIONAL { ?node "
    + _AM["modelSource"]
    + ' ?source } BIND("model_written" AS ?kind) } '
    + "UNION { ?node a "
    + _AM["Episode"]
    + " ; "
    + _AM["actedOn"]
    + ' ?object . BIND("episode_recorded" AS ?kind) } '
    + "UNION { ?node a "
    + _AM["Handle"]
    + " . ?object "
    + _AM["hasHandle"]
    + ' ?node . BIND("handle_written" AS ?kind) } }'
)


def classify_changes(smap: SemanticMap, nodes: Iterable[Any]) -> list[dict[str, Any]]:
    """Events (``{"event", "object", "node", "time"}``) for changed nodes of ``smap``.

    Nodes that are no longer in the map (deleted) or are not artimap resources give none;
    if nothing classifies, one ``map_changed`` event without an object is returned.
    """
    iris = sorted({str(n) for n in nodes if isinstance(n, URIRef)})
    now = time.time()
    events: list[dict[str, Any]] = []
    if iris:
        values = " ".join(f"<{i}>" for i in iris if not set(i) & set('<>"{}|^`\\ '))
        if values:
            res = smap.query(_CLASSIFY.replace("@VALUES@", values))
            if isinstance(res, dict):
                for row in res["results"]["bindings"]:
                    kind = row["kind"]["value"]
                    source = row.get("source", {}).get("value", "")
                    if kind == "model_written" and "#" in source:
                        # model_learned / model_taught / model_prior
                        kind = "model_" + source.rsplit("#", 1)[1].lower()
                    events.append(
                        {
                            "event": kind,
                            "object": row["object"]["value"],
                            "node": row["node"]["value"],
                            "time": now,
                        }
                    )
    if not events:
        events.append({"event": "map_changed", "object": None, "time": now})
    return events


def watch_map(
    smap: SemanticMap, listener: Callable[[list[dict[str, Any]]], None]
) -> Callable[[], None]:
    """Call ``listener`` with the events of every write ``smap`` commits from now on;
    returns a function that stops it."""

    def on_change(changed: frozenset[str]) -> None:
        # a broken listener must never fail a committed write
        with contextlib.suppress(Exception):
            listener(classify_changes(smap, [URIRef(i) for i in changed]))

    return smap.subscribe(on_change)
