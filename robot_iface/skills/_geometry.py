"""Collision geometry of the kitchen as the robot perceives it, and of the robot itself.

The kitchen is what the robot knows: boxes from the map (fronts, carcasses, counters) and
the current point cloud. The simulator's own bodies are never consulted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from articulation import FloatArray, Pose, readonly
from articulation.errors import InvalidInputError
from robot_iface.robot import Robot

__all__ = ["Box", "CollisionWorld", "GripperGeometry", "RobotGeometry", "scan_points"]


@dataclass(frozen=True, slots=True, eq=False)
class Box:
    """An oriented box: ``X_world_box`` at its centre and half extents (3,) metres."""

    X_world_box: Pose
    half_extents: FloatArray
    name: str = ""

    def __post_init__(self) -> None:
        he = readonly(self.half_extents, (3,), name="half_extents")
        if np.any(he < 0):
            raise InvalidInputError(f"half_extents must be >= 0 (got {he.tolist()})")
        object.__setattr__(self, "half_extents", he)

    def distance(self, points_world: npt.ArrayLike) -> FloatArray:
        """(N,) distance (metres) from each point to the box; negative depth inside."""
        local = self.X_world_box.inverse().transform_points(points_world)
        d = np.abs(local) - self.half_extents
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
        inside = np.minimum(np.max(d, axis=1), 0.0)
        return np.asarray(outside + inside, dtype=np.float64)

    def corners(self) -> FloatArray:
        """(8, 3) corners in the world frame."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return self.X_world_box.transform_points(signs * self.half_extents)


class RobotGeometry(Protocol):
    """Collision spheres of the robot's arm at joint positions ``q``."""

    def spheres_base(self, q: FloatArray) -> FloatArray:
        """(K, 4) sphere centres (metres, base frame) and radii."""
        ...


@dataclass(frozen=True, slots=True)
class GripperGeometry:
    """The hand and wrist as a chain of spheres along the approach axis behind the tool frame.

    Only the gripper pose is known through the ``Robot`` protocol; the hand and wrist are the
    parts that come near a cabinet front when reaching a handle, which is what the approach,
    retreat and transfer motions must keep clear.

    Attributes
    ----------
    robot : provides ``forward_kinematics``.
    offsets_m : distances behind the tool frame (along -z of the gripper) of the sphere centres.
    radius_m : sphere radius.
    finger_radius_m : radius of the sphere at the fingertips (the tool frame itself).
    """

    robot: Robot
    offsets_m: tuple[float, ...] = (0.06, 0.12, 0.2, 0.28)
    radius_m: float = 0.06
    finger_radius_m: float = 0.02

    def spheres_base(self, q: FloatArray) -> FloatArray:
        X = self.robot.forward_kinematics(np.asarray(q, dtype=np.float64))
        local = np.zeros((len(self.offsets_m) + 1, 3))
        local[1:, 2] = -np.asarray(self.offsets_m)
        centres = X.transform_points(local)
        radii = np.full(len(local), self.radius_m)
        radii[0] = self.finger_radius_m
        return np.column_stack([centres, radii])


@dataclass(slots=True, eq=False)
class CollisionWorld:
    """Obstacles in the world frame: boxes (from the map) and points (from the camera).

    Attributes
    ----------
    boxes : the map's boxes.
    points_world : (N, 3) metres, world frame; e.g. the current point cloud.
    margin_m : extra clearance required around every obstacle.
    """

    boxes: Sequence[Box] = ()
    points_world: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    margin_m: float = 0.01
    _tree: cKDTree | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        pts = readonly(self.points_world, (-1, 3), name="points_world")
        self.points_world = pts
        self._tree = cKDTree(pts) if len(pts) else None

    def clearance(self, spheres_world: FloatArray) -> float:
        """Smallest signed gap (metres) between the spheres (K, 4) and any obstacle."""
        s = np.asarray(spheres_world, dtype=np.float64).reshape(-1, 4)
        best = np.inf
        for box in self.boxes:
            best = min(best, float(np.min(box.distance(s[:, :3]) - s[:, 3])))
        if self._tree is not None:
            d, _ = self._tree.query(s[:, :3])
            best = min(best, float(np.min(np.asarray(d) - s[:, 3])))
        return float(best)

    def in_collision(self, spheres_world: FloatArray) -> bool:
        """True if any sphere comes closer than ``margin_m`` to an obstacle."""
        return self.clearance(spheres_world) < self.margin_m

    def without(self, names: Sequence[str]) -> CollisionWorld:
        """The same world without the boxes named ``names`` (e.g. the part being grasped)."""
        keep = [b for b in self.boxes if b.name not in set(names)]
        return CollisionWorld(keep, self.points_world, self.margin_m)


def scan_points(
    robot: Robot,
    *,
    n_views: int = 8,
    distance_m: float = 1.2,
    height_m: float = 0.3,
    voxel_m: float = 0.05,
    min_height_m: float = 0.03,
    base_radius_m: float = 0.42,
    base_height_m: float = 0.45,
    arm_radius_m: float = 0.15,
) -> FloatArray:
    """Look around with the head camera and return a voxel-filtered cloud of obstacles.

    The head looks at ``n_views`` points on a circle of ``distance_m`` around the base at
    ``height_m``; the fused cloud (world frame) keeps one point per ``voxel_m`` cell and
    drops the floor (below ``min_height_m``) and the robot itself: the base (a cylinder of
    ``base_radius_m`` up to ``base_height_m``) and the arm (within ``arm_radius_m`` of the
    hand and of the line from above the base centre to the hand).

    Returns
    -------
    (N, 3) float64, metres, world frame.
    """
    base = robot.base_pose()
    clouds = []
    for k in range(n_views):
        a = base.yaw + 2 * np.pi * k / n_views
        target = np.array(
            [base.x + distance_m * np.cos(a), base.y + distance_m * np.sin(a), height_m]
        )
        robot.point_head(target)
        clouds.append(robot.capture(low_res=True).point_cloud())
    pts = np.concatenate(clouds) if clouds else np.zeros((0, 3))
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    pts = pts[pts[:, 2] >= min_height_m]
    d = np.hypot(pts[:, 0] - base.x, pts[:, 1] - base.y)
    pts = pts[(d >= base_radius_m) | (pts[:, 2] > base_height_m)]
    hand = (base.as_pose() @ robot.forward_kinematics()).position
    top = np.array([base.x, base.y, 0.9])
    seg = hand - top
    t = np.clip(((pts - top) @ seg) / max(float(seg @ seg), 1e-9), 0.0, 1.0)
    dist_arm = np.linalg.norm(pts - (top + t[:, None] * seg), axis=1)
    pts = pts[dist_arm >= arm_radius_m]
    if len(pts) == 0:
        return np.zeros((0, 3))
    keys = np.floor(pts / voxel_m).astype(np.int64)
    _, idx = np.unique(keys, axis=0, return_index=True)
    return np.asarray(pts[np.sort(idx)], dtype=np.float64)
