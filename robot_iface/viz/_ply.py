"""A small PLY reader for the part files next to a map (points and triangle meshes), so
that drawing a stored map needs neither open3d nor a display."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from articulation import FloatArray
from articulation.errors import InvalidInputError

__all__ = ["read_ply"]

_SCALAR = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


def _scalar(name: str, path: Path) -> str:
    if name not in _SCALAR:
        raise InvalidInputError(f"{path}: unknown PLY property type {name!r}")
    return _SCALAR[name]


def read_ply(path: str | Path) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """The vertices and triangles of a PLY file (ASCII or binary, as open3d writes them).

    Returns
    -------
    vertices : (V, 3) float64, the ``x y z`` properties of the ``vertex`` element.
    triangles : (T, 3) int64 vertex indices of the ``face`` element; (0, 3) for a point
        cloud.

    Raises
    ------
    InvalidInputError
        Not a PLY file, an unknown format or type, a face that is not a triangle, an
        index out of range, or a file shorter than its header says.
    OSError
        The file cannot be read.
    """
    p = Path(path)
    data = p.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise InvalidInputError(f"{p} is not a PLY file (no 'ply' ... 'end_header' header)")
    body_start = data.index(b"\n", end) + 1
    fmt = ""
    # elements in order: (name, count, [(property, dtype)] or ("list", count_t, index_t))
    elements: list[tuple[str, int, list[tuple[str, str]] | tuple[str, str, str]]] = []
    for raw in data[:end].decode("ascii", errors="replace").splitlines()[1:]:
        words = raw.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            name, count, props = elements[-1]
            if words[1] == "list":
                elements[-1] = (name, count, ("list", _scalar(words[2], p), _scalar(words[3], p)))
            elif isinstance(props, list):
                props.append((words[-1], _scalar(words[1], p)))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InvalidInputError(f"{p}: unknown PLY format {fmt!r}")
    endian = ">" if fmt == "binary_big_endian" else "<"
    vertices: FloatArray = np.zeros((0, 3))
    triangles = np.zeros((0, 3), dtype=np.int64)
    if fmt == "ascii":
        tokens = data[body_start:].split()
        pos = 0
        for name, count, props in elements:
            if isinstance(props, list):
                width = len(props)
                table = np.array(tokens[pos : pos + count * width], dtype=float)
                pos += count * width
                if table.size != count * width:
                    raise InvalidInputError(f"{p} ends before its {count} {name} rows")
                table = table.reshape(count, width)
                if name == "vertex":
                    cols = [n for n, _ in props]
                    vertices = table[:, [cols.index(c) for c in "xyz"]]
            else:
                faces = []
                for _ in range(count):
                    n = int(tokens[pos])
                    faces.append([int(t) for t in tokens[pos + 1 : pos + 1 + n]])
                    pos += 1 + n
                triangles = _triangles(faces, p) if name == "face" else triangles
    else:
        pos = body_start
        for name, count, props in elements:
            if isinstance(props, list):
                dtype = np.dtype([(n, endian + t) for n, t in props])
                if pos + count * dtype.itemsize > len(data):
                    raise InvalidInputError(f"{p} ends before its {count} {name} rows")
                table = np.frombuffer(data, dtype=dtype, count=count, offset=pos)
                pos += count * dtype.itemsize
                if name == "vertex":
                    vertices = np.column_stack([table[c].astype(np.float64) for c in "xyz"])
            else:
                _, count_t, index_t = props
                # triangles only: every row is a count of 3 and three indices
                dtype = np.dtype([("n", endian + count_t), ("i", endian + index_t, (3,))])
                if pos + count * dtype.itemsize > len(data):
                    raise InvalidInputError(f"{p} ends before its {count} {name} rows")
                table = np.frombuffer(data, dtype=dtype, count=count, offset=pos)
                pos += count * dtype.itemsize
                if np.any(table["n"] != 3):
                    raise InvalidInputError(f"{p}: only triangle faces are supported")
                if name == "face":
                    triangles = table["i"].astype(np.int64)
    if len(triangles) and (triangles.min() < 0 or triangles.max() >= len(vertices)):
        raise InvalidInputError(f"{p}: a face index is outside the {len(vertices)} vertices")
    return np.ascontiguousarray(vertices, dtype=np.float64), triangles


def _triangles(faces: list[list[int]], path: Path) -> npt.NDArray[np.int64]:
    if any(len(f) != 3 for f in faces):
        raise InvalidInputError(f"{path}: only triangle faces are supported")
    return np.array(faces, dtype=np.int64).reshape(-1, 3)
