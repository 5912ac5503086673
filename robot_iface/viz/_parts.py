"""Stored reconstructed parts placed in the world: which part of an object is drawn, where
its frame is at the object's current configuration, and its files read back."""

from __future__ import annotations

import functools
import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlparse

import numpy as np
import numpy.typing as npt

from articulation import FloatArray, Pose
from articulation.errors import ArtimapError, InvalidInputError

__all__ = ["PlacedPart", "latest_part", "part_file", "place_part", "stored_part"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, eq=False)
class PlacedPart:
    """A stored part ready to draw, world frame.

    Attributes
    ----------
    points : (N, 3) metres, world frame.
    mesh : (vertices (V, 3) metres world frame, triangles (T, 3) indices), or None.
    X_world_part : where the part frame is drawn.
    configuration : the object's configuration it is drawn at (None: where recorded).
    """

    points: FloatArray
    mesh: tuple[FloatArray, npt.NDArray[np.int64]] | None
    X_world_part: Pose
    configuration: float | None


def latest_part(smap: Any, obj: str) -> Any:
    """The object's part written last (by its write's time; IRI order breaks ties), or None."""
    parts = smap.parts_of(obj)
    if len(parts) < 2:
        return parts[0] if parts else None
    res = smap.query(
        "PREFIX am: <https://w3id.org/artimap#>\n"
        "PREFIX prov: <http://www.w3.org/ns/prov#>\n"
        "SELECT ?p (MAX(STR(?t)) AS ?when) WHERE { <" + obj + "> am:hasPart ?p . "
        "?p prov:wasGeneratedBy ?w . ?w prov:endedAtTime ?t } GROUP BY ?p"
    )
    when = {
        row["p"]["value"]: row["when"]["value"]
        for row in res["results"]["bindings"]
        if "when" in row
    }
    return max(parts, key=lambda p: (when.get(p.iri, ""), p.iri))


def place_part(smap: Any, part: Any) -> tuple[Pose, float | None]:
    """Where the part frame is now and at which configuration.

    The part frame was at ``part.pose`` at ``part.configuration`` of its model
    (``part.model`` if still in the map, else the object's current model). It is drawn at
    the object's current configuration: the one its last episode reached, else closed
    (the model's range minimum), clipped to the range. Without a configuration, a model
    with a range, or with a rigid model it is drawn where it was recorded.

    Raises
    ------
    InvalidInputError
        The part has no pose (an older or imported map): its frame is unknown.
    """
    from robot_iface.tasks import part_pose, record_to_model

    if part.pose is None:
        raise InvalidInputError(f"part {part.iri} has no frame pose in the map")
    model = None
    if part.model is not None:
        try:
            model = smap.get_model(part.model)
        except ArtimapError:
            model = None
    if model is None:
        model = smap.current_model(part.object)
    if (
        part.configuration is None
        or model is None
        or model.range is None
        or model.kind not in ("prismatic", "revolute")
        or model.parameters is None
    ):
        return part.pose, None
    lo, hi = model.range
    reached = [e.configuration_reached for e in smap.episodes(part.object)]
    known = [q for q in reached if q is not None]
    q = float(np.clip(known[-1] if known else lo, lo, hi))
    return part_pose(record_to_model(model), part.configuration, q, part.pose), q


def part_file(ref: str, smap: Any) -> Path:
    """The local path of a part file reference: a ``file:`` URI, an absolute path, or a
    path relative to the map (an embedded store's directory; else the working directory)."""
    if ref.startswith("file:"):
        return Path(unquote(urlparse(ref).path))
    if "://" in ref:
        raise InvalidInputError(f"part file {ref!r} is not a local file")
    path = Path(ref)
    if path.is_absolute():
        return path
    store = str(getattr(smap, "store", ""))
    base = Path(store) if store and ":" not in store and Path(store).is_dir() else Path()
    return base / path


@functools.lru_cache(maxsize=128)
def _read_checked(path: Path, checksum: str) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """A part file's vertices and triangles once its checksum matched (cached by path and
    checksum: a map redrawn after every change reads each file once)."""
    from robot_iface.viz._ply import read_ply

    digest = "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()
    if digest != checksum:
        raise InvalidInputError(f"{path} is not the file the map names (checksum {digest})")
    vertices, triangles = read_ply(path)
    vertices.setflags(write=False)
    triangles.setflags(write=False)
    return vertices, triangles


def stored_part(smap: Any, part: Any) -> PlacedPart:
    """Read a stored part's files (checksums verified) and place it in the world.

    Raises
    ------
    InvalidInputError
        No frame pose, a file that is not the one the map names, or not a PLY file.
    OSError
        A file cannot be read.
    """
    X, q = place_part(smap, part)
    points, _ = _read_checked(part_file(part.file, smap), part.checksum)
    mesh = None
    if part.mesh_file is not None and part.mesh_checksum is not None:
        try:
            vertices, triangles = _read_checked(part_file(part.mesh_file, smap), part.mesh_checksum)
            if len(triangles):
                mesh = (X.transform_points(vertices), triangles)
        except (OSError, InvalidInputError) as exc:
            _log.warning("part %s: mesh not drawn (%s)", part.iri, exc)
    return PlacedPart(X.transform_points(points), mesh, X, q)
