"""Rigid transforms: the ``Pose`` value and quaternion helpers (x y z w order)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from articulation._types import FloatArray, readonly
from articulation.errors import InvalidInputError

#: Quaternions whose norm is off by more than this are rejected, not renormalised.
QUATERNION_NORM_TOLERANCE = 1e-3


def normalize_quaternion(q: npt.ArrayLike, *, name: str = "quaternion") -> FloatArray:
    """Return the unit quaternion ``q`` (x y z w), renormalised if within tolerance.

    Raises
    ------
    InvalidInputError
        If ``q`` is not 4 finite numbers or its norm differs from 1 by more than
        ``QUATERNION_NORM_TOLERANCE``.
    """
    arr = np.array(readonly(q, (4,), name=name))
    norm = float(np.linalg.norm(arr))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InvalidInputError(
            f"{name} must have unit norm within {QUATERNION_NORM_TOLERANCE} (got norm {norm:.6g})"
        )
    return readonly(arr / norm, (4,), name=name)


@dataclass(frozen=True, slots=True, eq=False)
class Pose:
    """Pose ``X_AB`` of frame B in frame A.

    Attributes
    ----------
    position : (3,) float64, metres, in frame A.
    quaternion : (4,) float64, x y z w, unit norm (renormalised within 1e-3 on creation).

    Examples
    --------
    >>> X_world_door = Pose.from_xyz_rpy((1.0, 0.0, 0.5), (0.0, 0.0, np.pi / 2))
    >>> X_door_handle = Pose((0.4, 0.0, 0.0))
    >>> np.round((X_world_door @ X_door_handle).position, 6).tolist()
    [1.0, 0.4, 0.5]
    """

    position: FloatArray
    quaternion: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", readonly(self.position, (3,), name="position"))
        object.__setattr__(self, "quaternion", normalize_quaternion(self.quaternion))

    # construction -------------------------------------------------------------------------
    @classmethod
    def identity(cls) -> Pose:
        """The identity transform."""
        return cls(np.zeros(3))

    @classmethod
    def from_matrix(cls, matrix: npt.ArrayLike) -> Pose:
        """Pose from a 4x4 homogeneous matrix (the rotation part is re-orthonormalised)."""
        m = readonly(matrix, (4, 4), name="matrix")
        return cls(m[:3, 3], Rotation.from_matrix(m[:3, :3]).as_quat())

    @classmethod
    def from_xyz_rpy(cls, xyz: npt.ArrayLike, rpy: npt.ArrayLike = (0.0, 0.0, 0.0)) -> Pose:
        """Pose from a position (metres) and fixed-axis roll, pitch, yaw (radians)."""
        rpy_arr = readonly(rpy, (3,), name="rpy")
        return cls(np.asarray(xyz), Rotation.from_euler("xyz", rpy_arr).as_quat())

    @classmethod
    def from_array(cls, row: npt.ArrayLike) -> Pose:
        """Pose from one trajectory row ``x y z qx qy qz qw``."""
        r = readonly(row, (7,), name="pose row")
        return cls(r[:3], r[3:])

    # views --------------------------------------------------------------------------------
    @property
    def rotation(self) -> Rotation:
        """The orientation as a scipy ``Rotation``."""
        return Rotation.from_quat(np.array(self.quaternion))

    def rotation_matrix(self) -> FloatArray:
        """(3, 3) rotation matrix."""
        return np.asarray(self.rotation.as_matrix(), dtype=np.float64)

    def matrix(self) -> FloatArray:
        """(4, 4) homogeneous matrix."""
        m = np.eye(4)
        m[:3, :3] = self.rotation_matrix()
        m[:3, 3] = self.position
        return m

    def as_array(self) -> FloatArray:
        """(7,) row ``x y z qx qy qz qw``."""
        return np.concatenate([self.position, self.quaternion])

    def yaw(self) -> float:
        """Heading about world z (radians), of the frame's x axis projected on the floor."""
        x_axis = self.rotation_matrix()[:, 0]
        return float(np.arctan2(x_axis[1], x_axis[0]))

    # algebra ------------------------------------------------------------------------------
    def __matmul__(self, other: Pose) -> Pose:
        """Compose: ``X_AC = X_AB @ X_BC``."""
        if not isinstance(other, Pose):
            return NotImplemented
        rot = self.rotation
        return Pose(
            self.position + rot.apply(np.array(other.position)),
            (rot * other.rotation).as_quat(),
        )

    def inverse(self) -> Pose:
        """``X_BA`` from ``X_AB``."""
        inv = self.rotation.inv()
        return Pose(-inv.apply(np.array(self.position)), inv.as_quat())

    def transform_points(self, points: npt.ArrayLike) -> FloatArray:
        """Map (N, 3) points from frame B to frame A."""
        pts = readonly(points, (-1, 3), name="points")
        return (
            np.asarray(self.rotation.apply(np.array(pts)), dtype=np.float64).reshape(-1, 3)
            + self.position
        )

    def isclose(self, other: Pose, *, atol_m: float = 1e-9, atol_rad: float = 1e-9) -> bool:
        """True if positions agree within ``atol_m`` and orientations within ``atol_rad``."""
        d_pos = float(np.linalg.norm(self.position - other.position))
        return d_pos <= atol_m and rotation_angle(self.quaternion, other.quaternion) <= atol_rad

    def __repr__(self) -> str:
        p = ", ".join(f"{v:.4f}" for v in self.position)
        q = ", ".join(f"{v:.4f}" for v in self.quaternion)
        return f"Pose(position=[{p}], quaternion=[{q}])"


def rotation_angle(q_a: npt.ArrayLike, q_b: npt.ArrayLike) -> float:
    """Shortest rotation angle (radians, in [0, pi]) between two unit quaternions x y z w."""
    a = np.asarray(q_a, dtype=np.float64)
    b = np.asarray(q_b, dtype=np.float64)
    dot = abs(float(np.dot(a, b))) / float(np.linalg.norm(a) * np.linalg.norm(b))
    return 2.0 * math.acos(min(1.0, dot))
