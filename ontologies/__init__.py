"""The artimap OWL ontology and SHACL shapes, as package data; read through ``knowledge``."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

__all__ = ["path_of"]


def path_of(name: str) -> Path:
    """Filesystem path of an ontology file shipped in this package, e.g. ``"artimap.ttl"``."""
    return Path(str(files(__name__).joinpath(name)))
