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

__all__ = [
    "PART_SUFFIX",
    "ArmGeometry",
    "Box",
    "CollisionWorld",
    "GripperGeometry",
    "RobotGeometry",
    "default_geometry",
    "scan_points",
]

#: Name suffix of a box that is the moving part of an object (a drawer, a door leaf): the
#: box named ``iri + PART_SUFFIX`` moves with the part; the box named ``iri`` stays.
PART_SUFFIX = "#part"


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

    def self_clearance(self, q: FloatArray) -> float:
        """Smallest gap (metres) between the arm and the robot's own body (inf if unknown)."""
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

    def self_clearance(self, q: FloatArray) -> float:
        """The hand alone knows nothing of the robot's body: always ``inf``."""
        return float("inf")


#: Modified (Craig) Denavit-Hartenberg parameters ``(a, d, alpha)`` of the seven joints of a
#: Franka Emika Panda arm (metres, radians), then the flange 0.107 m along the last z.
PANDA_DH: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
)
PANDA_FLANGE_M = 0.107

# Link volumes of the Panda as spheres along segments. Each entry: (frame a, point in a,
# frame b, point in b, radius, sphere count); frames 0..7 are the DH frames (0 = the arm's
# mount), 8 the flange, 9 the hand (z along the approach, y along the fingers, origin at
# the flange). Radii cover the real links' outer shells.
_PANDA_LINKS: tuple[tuple[int, tuple[float, ...], int, tuple[float, ...], float, int], ...] = (
    (0, (0.0, 0.0, 0.12), 1, (0.0, 0.0, 0.0), 0.075, 3),  # link 1
    (2, (0.0, 0.0, 0.0), 3, (0.0, 0.0, 0.0), 0.07, 5),  # link 2-3: upper arm
    (3, (0.0, 0.0, 0.0), 4, (0.0, 0.0, 0.0), 0.07, 2),  # link 4: elbow
    (4, (0.0, 0.0, 0.0), 5, (0.0, 0.0, -0.384), 0.065, 2),  # link 5: elbow to forearm
    (5, (0.0, 0.0, -0.384), 5, (0.0, 0.0, -0.05), 0.06, 6),  # link 5: forearm
    (5, (0.0, 0.0, 0.0), 7, (0.0, 0.0, 0.0), 0.065, 3),  # link 6: wrist
    (7, (0.0, 0.0, 0.0), 8, (0.0, 0.0, 0.0), 0.055, 2),  # link 7: flange
    (9, (0.0, 0.0, 0.06), 9, (0.0, 0.0, 0.06), 0.045, 1),  # hand body
    (9, (0.0, -0.065, 0.065), 9, (0.0, 0.065, 0.065), 0.035, 3),  # hand body, across
    (9, (0.0, 0.0, 0.1034), 9, (0.0, 0.0, 0.1034), 0.02, 1),  # fingertips
)
#: Index of the first link (in ``_PANDA_LINKS``) checked against the robot's own body.
_PANDA_SELF_FROM = 3
_PANDA_HAND_YAW = -np.pi / 4
_PANDA_TCP_M = 0.1034


_DH = np.array(PANDA_DH)
_COS_AL, _SIN_AL = np.cos(_DH[:, 2]), np.sin(_DH[:, 2])
_FLANGE = np.eye(4)
_FLANGE[2, 3] = PANDA_FLANGE_M
_HAND = np.eye(4)
_HAND[:2, :2] = [
    [np.cos(_PANDA_HAND_YAW), -np.sin(_PANDA_HAND_YAW)],
    [np.sin(_PANDA_HAND_YAW), np.cos(_PANDA_HAND_YAW)],
]
_TCP = np.eye(4)
_TCP[2, 3] = _PANDA_TCP_M
# the link spheres, flattened: frame and local point of both ends, interpolation weight
_SPH_FA = np.concatenate([np.full(n, fa) for fa, _, _, _, _, n in _PANDA_LINKS])
_SPH_FB = np.concatenate([np.full(n, fb) for _, _, fb, _, _, n in _PANDA_LINKS])
_SPH_PA = np.concatenate([np.tile(pa, (n, 1)) for _, pa, _, _, _, n in _PANDA_LINKS])
_SPH_PB = np.concatenate([np.tile(pb, (n, 1)) for _, _, _, pb, _, n in _PANDA_LINKS])
_SPH_T = np.concatenate(
    [np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(1) for *_, n in _PANDA_LINKS]
)
_SPH_R = np.concatenate([np.full(n, r) for *_, r, n in _PANDA_LINKS])
_SPH_LINK = np.concatenate([np.full(n, i) for i, (*_, n) in enumerate(_PANDA_LINKS)])


def panda_frames(q: FloatArray) -> FloatArray:
    """(11, 4, 4) frames of a Panda arm at ``q`` (7,) in its mount frame.

    Frames 0-7: the DH frames (0 = the mount); 8: the flange; 9: the hand; 10: the tool
    frame between the fingertips (the ``Robot`` protocol's gripper frame).
    """
    th = np.asarray(q, dtype=np.float64)
    ct, st = np.cos(th), np.sin(th)
    T = np.zeros((7, 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 0, 3] = ct, -st, _DH[:, 0]
    T[:, 1, 0], T[:, 1, 1] = st * _COS_AL, ct * _COS_AL
    T[:, 1, 2], T[:, 1, 3] = -_SIN_AL, -_DH[:, 1] * _SIN_AL
    T[:, 2, 0], T[:, 2, 1] = st * _SIN_AL, ct * _SIN_AL
    T[:, 2, 2], T[:, 2, 3] = _COS_AL, _DH[:, 1] * _COS_AL
    T[:, 3, 3] = 1.0
    out = np.empty((11, 4, 4))
    out[0] = np.eye(4)
    for i in range(7):
        out[i + 1] = out[i] @ T[i]
    out[8] = out[7] @ _FLANGE
    out[9] = out[8] @ _HAND
    out[10] = out[9] @ _TCP
    return out


@dataclass(frozen=True, slots=True, eq=False)
class ArmGeometry:
    """The whole arm (every link, the hand and the fingers) as spheres from its kinematics.

    The ``Robot`` protocol gives the gripper pose only; the link poses come from the arm's
    kinematic description (a Panda's DH parameters), placed on the base by the protocol's
    own forward kinematics (``X_base_mount = FK(q) @ tcp(q)^-1``, recomputed when the torso
    moves). ``for_robot`` checks the description against the robot's forward kinematics
    and refuses a robot it does not describe.

    The robot's own body (``body_boxes``: the base below the arm, the torso column behind
    it) is checked against the links from the forearm on (``self_clearance``).

    Attributes
    ----------
    robot : provides ``forward_kinematics`` and ``torso_height``.
    inflate_m : added to every link radius.
    base_box : (centre (3,), half extents (3,)) of the mobile base, base frame, metres.
    torso_box : (centre, half extents) of the torso column in the arm's mount frame.
    """

    robot: Robot
    inflate_m: float = 0.0
    base_box: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.0, 0.0, 0.17),
        (0.28, 0.28, 0.15),
    )
    torso_box: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (-0.2, 0.0, 0.395),
        (0.1, 0.14, 0.475),
    )
    _mount: dict[float, FloatArray] = field(default_factory=dict, repr=False)
    _bodies: dict[float, CollisionWorld] = field(default_factory=dict, repr=False)
    _last: dict[bytes, FloatArray] = field(default_factory=dict, repr=False)

    @classmethod
    def for_robot(cls, robot: Robot, *, tolerance_m: float = 0.002) -> ArmGeometry | None:
        """The arm geometry if the robot's arm is a Panda (checked by FK), else None."""
        lo, hi = (np.asarray(a, dtype=np.float64) for a in robot.arm_joint_limits())
        if lo.shape != (7,):
            return None
        geom = cls(robot)
        mounts = []
        for t in (0.3, 0.5, 0.7):
            q = lo + t * (hi - lo)
            q[0] = lo[0] + (1 - t) * (hi[0] - lo[0])
            X = robot.forward_kinematics(q).matrix()
            mounts.append(X @ np.linalg.inv(panda_frames(q)[10]))
        ref = mounts[0]
        for m in mounts[1:]:
            if np.linalg.norm(m[:3, 3] - ref[:3, 3]) > tolerance_m:
                return None
            if np.linalg.norm(m[:3, :3] - ref[:3, :3]) > 10 * tolerance_m:
                return None
        return geom

    def X_base_mount(self) -> FloatArray:
        """(4, 4) the arm's mount in the base frame at the current torso height."""
        h = round(float(self.robot.torso_height()), 4)
        m = self._mount.get(h)
        if m is None:
            lo, hi = (np.asarray(a, dtype=np.float64) for a in self.robot.arm_joint_limits())
            q = (lo + hi) / 2
            m = self.robot.forward_kinematics(q).matrix() @ np.linalg.inv(panda_frames(q)[10])
            self._mount[h] = m
        return m

    def frames_base(self, q: FloatArray) -> FloatArray:
        """(11, 4, 4) the arm's frames (see ``panda_frames``) in the base frame."""
        return self.X_base_mount() @ panda_frames(q)

    def spheres_base(self, q: FloatArray) -> FloatArray:
        """(K, 4) sphere centres (metres, base frame) and radii of every link and the hand."""
        qa = np.asarray(q, dtype=np.float64)
        key = qa.tobytes() + np.float64(self.robot.torso_height()).tobytes()
        hit = self._last.get(key)
        if hit is not None:
            return hit.copy()
        out = self._spheres(self.frames_base(qa))
        self._last.clear()  # one entry: the collision check and the self check share it
        self._last[key] = out
        return out.copy()

    def link_of_sphere(self) -> FloatArray:
        """(K,) index of the link (0 = the shoulder ... 9 = the fingertips) of each sphere."""
        return _SPH_LINK.copy()

    def _spheres(self, F: FloatArray) -> FloatArray:
        a = np.einsum("kij,kj->ki", F[_SPH_FA, :3, :3], _SPH_PA) + F[_SPH_FA, :3, 3]
        b = np.einsum("kij,kj->ki", F[_SPH_FB, :3, :3], _SPH_PB) + F[_SPH_FB, :3, 3]
        c = a + _SPH_T[:, None] * (b - a)
        return np.column_stack([c, _SPH_R + self.inflate_m])

    def _body(self) -> CollisionWorld:
        h = round(float(self.robot.torso_height()), 4)
        key = -1.0 - h
        body = self._bodies.get(key)
        if body is None:
            tc, th = self.torso_box
            torso = Box(
                Pose.from_matrix(self.X_base_mount()) @ Pose(np.asarray(tc)), np.asarray(th)
            )
            bc, bh = self.base_box
            body = CollisionWorld([torso, Box(Pose(np.asarray(bc)), np.asarray(bh))], margin_m=0.0)
            self._bodies[key] = body
        return body

    def self_clearance(self, q: FloatArray) -> float:
        """Smallest gap (metres) between the forearm, wrist and hand and the robot's body."""
        s = self.spheres_base(q)[_SPH_LINK >= _PANDA_SELF_FROM]
        return self._body().clearance(s)


def default_geometry(robot: Robot) -> RobotGeometry:
    """The whole arm if its kinematics are known (``ArmGeometry``), else the hand alone."""
    arm = ArmGeometry.for_robot(robot)
    return arm if arm is not None else GripperGeometry(robot)


@dataclass(slots=True, eq=False)
class CollisionWorld:
    """Obstacles in the world frame: boxes (from the map) and points (from the camera).

    A box named ``iri + PART_SUFFIX`` is the moving part of object ``iri`` (a drawer, a door
    leaf): ``move_box`` puts it where the part is now (from the learned model), so planned
    motions keep clear of a part left open.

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
    _R: FloatArray = field(init=False, repr=False, default_factory=lambda: np.zeros((0, 3, 3)))
    _t: FloatArray = field(init=False, repr=False, default_factory=lambda: np.zeros((0, 3)))
    _he: FloatArray = field(init=False, repr=False, default_factory=lambda: np.zeros((0, 3)))

    def __post_init__(self) -> None:
        pts = readonly(self.points_world, (-1, 3), name="points_world")
        self.points_world = pts
        self._tree = cKDTree(pts) if len(pts) else None
        self._index_boxes()

    def _index_boxes(self) -> None:
        self.boxes = tuple(self.boxes)
        if self.boxes:
            self._R = np.array([b.X_world_box.rotation_matrix() for b in self.boxes])
            self._t = np.array([b.X_world_box.position for b in self.boxes])
            self._he = np.array([b.half_extents for b in self.boxes])
        else:
            self._R, self._t, self._he = np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3))

    def box_distances(self, points_world: npt.ArrayLike) -> FloatArray:
        """(N, B) signed distance (metres) of each point to each box (negative inside)."""
        p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        if not self.boxes:
            return np.zeros((len(p), 0))
        # local coordinates of every point in every box: R^T (p - t)
        local = np.einsum("bji,nbj->nbi", self._R, p[:, None, :] - self._t[None, :, :])
        d = np.abs(local) - self._he[None, :, :]
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=2)
        inside = np.minimum(np.max(d, axis=2), 0.0)
        return np.asarray(outside + inside, dtype=np.float64)

    def clearance(self, spheres_world: FloatArray) -> float:
        """Smallest signed gap (metres) between the spheres (K, 4) and any obstacle."""
        s = np.asarray(spheres_world, dtype=np.float64).reshape(-1, 4)
        best = np.inf
        if self.boxes and len(s):
            best = float(np.min(self.box_distances(s[:, :3]) - s[:, 3:4]))
        if self._tree is not None and len(s):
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

    def box(self, name: str) -> Box | None:
        """The box named ``name``, or None."""
        return next((b for b in self.boxes if b.name == name), None)

    def move_box(self, name: str, X_world_box: Pose) -> None:
        """Put the box named ``name`` at ``X_world_box`` (in place: every user sees it)."""
        if self.box(name) is None:
            raise InvalidInputError(f"the world has no box named {name!r}")
        self.boxes = [
            Box(X_world_box, b.half_extents, b.name) if b.name == name else b for b in self.boxes
        ]
        self._index_boxes()

    def with_points(self, points_world: npt.ArrayLike) -> CollisionWorld:
        """A world with the same boxes and ``points_world`` (N, 3) added to the cloud."""
        pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        return CollisionWorld(self.boxes, np.concatenate([self.points_world, pts]), self.margin_m)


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
