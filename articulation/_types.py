"""Array type aliases and the read-only array helper shared by every package."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from articulation.errors import InvalidInputError

FloatArray = npt.NDArray[np.float64]
Trajectory = FloatArray  # (N, 7): x y z qx qy qz qw, metres; or (N, 3) position only


def readonly(value: npt.ArrayLike, shape: tuple[int, ...], *, name: str = "array") -> FloatArray:
    """Return a read-only float64 copy of ``value`` after checking its shape and finiteness.

    Parameters
    ----------
    value : array-like
    shape : tuple of int; ``-1`` matches any length on that axis.
    name : used in the error message.

    Raises
    ------
    InvalidInputError
        If the shape differs or any entry is NaN or infinite.
    """
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric (got {value!r})") from exc
    if arr.ndim != len(shape) or any(
        s not in (-1, a) for s, a in zip(shape, arr.shape, strict=True)
    ):
        want = "(" + ", ".join("N" if s == -1 else str(s) for s in shape) + ")"
        raise InvalidInputError(f"{name} must have shape {want} (got {arr.shape})")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite (got NaN or inf in {arr.tolist()})")
    arr.setflags(write=False)
    return arr
