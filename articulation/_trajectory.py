"""The noise model, trajectory validation at the boundary, and trajectory file readers."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from articulation._pose import QUATERNION_NORM_TOLERANCE, Pose
from articulation._types import FloatArray, Trajectory
from articulation.errors import DegenerateDataError, InvalidInputError


@dataclass(frozen=True, slots=True, eq=False)
class NoiseModel:
    """Gaussian tracking noise of the observed grasp poses, plus an outlier mixture.

    Attributes
    ----------
    sigma_position_m : float, metres; standard deviation per axis of the position.
    sigma_orientation_rad : float, radians; standard deviation per axis of the rotation
        vector of the orientation error (5 mm / 2 degrees is a realistic gripper track).
    orientation : bool; use orientations in the likelihood when the trajectory has them.
        Position-only ``(N, 3)`` trajectories ignore orientation regardless.
    """

    sigma_position_m: float = 0.005
    sigma_orientation_rad: float = 0.035
    orientation: bool = True

    def __post_init__(self) -> None:
        for name in ("sigma_position_m", "sigma_orientation_rad"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise InvalidInputError(
                    f"NoiseModel.{name} must be a finite float > 0 (got {value!r})"
                )
        object.__setattr__(self, "sigma_position_m", float(self.sigma_position_m))
        object.__setattr__(self, "sigma_orientation_rad", float(self.sigma_orientation_rad))
        object.__setattr__(self, "orientation", bool(self.orientation))


def validate_trajectory(
    trajectory: npt.ArrayLike, *, min_poses: int = 1, name: str = "trajectory"
) -> Trajectory:
    """Check a trajectory and return a float64 copy with renormalised quaternions.

    Parameters
    ----------
    trajectory : (N, 7) ``x y z qx qy qz qw`` (metres, unit quaternions) or (N, 3) ``x y z``.
    min_poses : the least N the caller needs.

    Returns
    -------
    (N, 7) or (N, 3) float64, a fresh array (the input is never modified).

    Raises
    ------
    InvalidInputError
        Wrong shape, NaN/inf, or a quaternion whose norm is off by more than 1e-3.
    DegenerateDataError
        Fewer than ``min_poses`` poses.
    """
    try:
        arr = np.array(trajectory, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a numeric (N, 7) or (N, 3) array") from exc
    if arr.ndim != 2 or arr.shape[1] not in (3, 7):
        raise InvalidInputError(
            f"{name} must have shape (N, 7) (x y z qx qy qz qw) or (N, 3) (x y z) (got {arr.shape})"
        )
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        raise InvalidInputError(
            f"{name} must be finite (NaN or inf in row(s) {np.flatnonzero(bad)[:5].tolist()})"
        )
    if arr.shape[1] == 7 and len(arr):
        norms = np.linalg.norm(arr[:, 3:], axis=1)
        off = np.abs(norms - 1.0) > QUATERNION_NORM_TOLERANCE
        if off.any():
            i = int(np.flatnonzero(off)[0])
            raise InvalidInputError(
                f"{name} quaternions must have unit norm within {QUATERNION_NORM_TOLERANCE} "
                f"(row {i} has norm {norms[i]:.6g}; {int(off.sum())} row(s) off)"
            )
        arr[:, 3:] /= norms[:, None]
    if len(arr) < min_poses:
        raise DegenerateDataError(f"{name} must have at least {min_poses} poses (got {len(arr)})")
    return arr


def pose_row(pose: Pose | npt.ArrayLike) -> FloatArray:
    """One pose as a (7,) row or a position as (3,), validated."""
    if isinstance(pose, Pose):
        return pose.as_array()
    row = validate_trajectory(np.atleast_2d(np.asarray(pose, dtype=np.float64)), name="pose")
    if len(row) != 1:
        raise InvalidInputError(f"pose must be a Pose, (7,) or (3,) array (got {len(row)} rows)")
    return np.asarray(row[0], dtype=np.float64)


_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a trajectory file: Sturm's whitespace logs or CSV with a header.

    Whitespace logs have 3, 7 or 9 columns per line: ``x y z [qx qy qz qw [w h]]``
    (the last two, a detector's rectangle size, are dropped). CSV files start with a header
    naming ``x,y,z`` and optionally ``qx,qy,qz,qw``, optionally after a first column ``t``.
    Blank lines and lines starting with ``#`` are skipped.

    Returns
    -------
    (N, 7) or (N, 3) float64, metres; quaternions renormalised (within 1e-3).

    Raises
    ------
    InvalidInputError
        An unreadable line, an inconsistent column count, a bad header or bad values.
    OSError
        The file cannot be read.
    """
    p = Path(path)
    text = p.read_text(encoding="utf-8", errors="replace")
    lines = [
        (i + 1, line.strip())
        for i, line in enumerate(text.splitlines())
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        raise InvalidInputError(f"{p}: no poses in file")
    first = lines[0][1]
    if "," in first and not all(_NUMBER.match(tok.strip()) for tok in first.split(",")):
        rows = _read_csv(p, lines)
    else:
        rows = _read_whitespace(p, lines)
    try:
        return validate_trajectory(rows, name=str(p))
    except (InvalidInputError, DegenerateDataError) as exc:
        raise InvalidInputError(str(exc)) from exc


def _parse_row(p: Path, lineno: int, tokens: list[str]) -> list[float]:
    try:
        return [float(tok) for tok in tokens]
    except ValueError:
        raise InvalidInputError(f"{p}:{lineno}: not a number in {' '.join(tokens)!r}") from None


def _read_whitespace(p: Path, lines: list[tuple[int, str]]) -> FloatArray:
    rows: list[list[float]] = []
    width = None
    for lineno, line in lines:
        tokens = line.replace(",", " ").split()
        if width is None:
            width = len(tokens)
            if width not in (3, 7, 9):
                raise InvalidInputError(
                    f"{p}:{lineno}: expected 3, 7 or 9 columns (x y z [qx qy qz qw [w h]]), "
                    f"got {width}"
                )
        elif len(tokens) != width:
            raise InvalidInputError(
                f"{p}:{lineno}: expected {width} columns like the first line, got {len(tokens)}"
            )
        rows.append(_parse_row(p, lineno, tokens)[:7])
    return np.asarray(rows, dtype=np.float64)


def _read_csv(p: Path, lines: list[tuple[int, str]]) -> FloatArray:
    header = [h.strip().lower() for h in lines[0][1].split(",")]
    if header and header[0] in ("t", "time", "stamp"):
        header = header[1:]
        skip = 1
    else:
        skip = 0
    if header not in (["x", "y", "z"], ["x", "y", "z", "qx", "qy", "qz", "qw"]):
        raise InvalidInputError(
            f"{p}:{lines[0][0]}: CSV header must be x,y,z[,qx,qy,qz,qw] with an optional "
            f"t first (got {lines[0][1]!r})"
        )
    rows: list[list[float]] = []
    for lineno, line in lines[1:]:
        tokens = [tok.strip() for tok in line.split(",")]
        if len(tokens) != len(header) + skip:
            raise InvalidInputError(
                f"{p}:{lineno}: expected {len(header) + skip} comma-separated values, "
                f"got {len(tokens)}"
            )
        rows.append(_parse_row(p, lineno, tokens)[skip:])
    if not rows:
        raise InvalidInputError(f"{p}: CSV header but no poses")
    return np.asarray(rows, dtype=np.float64)
