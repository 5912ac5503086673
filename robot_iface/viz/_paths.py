"""Entity paths of a recording: they mirror the map (kitchen / object / handle / model)."""

from __future__ import annotations

import re

__all__ = ["entity_name", "object_path"]

_BAD = re.compile(r"[^A-Za-z0-9_\-]+")


def entity_name(iri: str | None, default: str = "unnamed") -> str:
    """A readable entity-path part from an IRI: its last segment, made path-safe."""
    if not iri:
        return default
    tail = iri.rstrip("/#").rsplit("/", 1)[-1].rsplit("#", 1)[-1]
    name = _BAD.sub("_", tail).strip("_")
    return name or default


def object_path(object_iri: str, kitchen_iri: str | None) -> str:
    """``map/{kitchen}/{object}``: where an object and its parts are logged."""
    return f"map/{entity_name(kitchen_iri, 'kitchen')}/{entity_name(object_iri)}"
