"""Boundary checks shared by the mapping modules (shapes, dtypes, finiteness)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from articulation import FloatArray
from articulation.errors import InvalidInputError


def check_depth(depth: npt.ArrayLike) -> FloatArray:
    """Depth image (H, W), metres, NaN = no return; returned as float64 (a copy)."""
    arr = np.asarray(depth)
    if arr.ndim != 2 or arr.shape[0] < 2 or arr.shape[1] < 2:
        raise InvalidInputError(f"depth must have shape (H, W) with H, W >= 2 (got {arr.shape})")
    if not np.issubdtype(arr.dtype, np.floating):
        raise InvalidInputError(f"depth must be a float array in metres (got dtype {arr.dtype})")
    out = np.array(arr, dtype=np.float64)
    if np.any(np.isinf(out)):
        raise InvalidInputError("depth must not contain inf (use NaN for no return)")
    if np.any(out[np.isfinite(out)] < 0):
        raise InvalidInputError("depth must be >= 0 metres where it is not NaN")
    out[out <= 0] = np.nan
    return out


def check_rgb(rgb: npt.ArrayLike, shape: tuple[int, int]) -> npt.NDArray[np.uint8]:
    """Colour image (H, W, 3) uint8 matching the depth image's (H, W)."""
    arr = np.asarray(rgb)
    if arr.shape != (*shape, 3) or arr.dtype != np.uint8:
        raise InvalidInputError(
            f"rgb must be uint8 of shape {(*shape, 3)} (got {arr.dtype} {arr.shape})"
        )
    return arr


def check_intrinsics(K: npt.ArrayLike) -> FloatArray:
    """Pinhole matrix (3, 3) with positive focal lengths."""
    arr = np.asarray(K, dtype=np.float64)
    if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"K must be a finite (3, 3) matrix (got shape {arr.shape})")
    if arr[0, 0] <= 0 or arr[1, 1] <= 0:
        raise InvalidInputError(f"K must have fx, fy > 0 (got {arr[0, 0]}, {arr[1, 1]})")
    return arr


def check_points(points: npt.ArrayLike, name: str, *, min_count: int = 0) -> FloatArray:
    """Finite (N, 3) float64 points (a copy)."""
    try:
        arr = np.array(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric (N, 3) points") from exc
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidInputError(f"{name} must have shape (N, 3) (got {arr.shape})")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite (got NaN or inf)")
    if arr.shape[0] < min_count:
        raise InvalidInputError(
            f"{name} must hold at least {min_count} points (got {arr.shape[0]})"
        )
    return arr


def check_positive(value: float, name: str) -> float:
    """A finite, strictly positive float."""
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise InvalidInputError(f"{name} must be a finite number > 0 (got {value!r})")
    return v
