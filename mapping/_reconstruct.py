"""Reconstruction of a moving part from clouds recorded at known gripper poses, and
opening-state estimation of a known part from one new cloud."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize_scalar
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from articulation import FloatArray, Pose, readonly
from articulation.errors import DegenerateDataError, InvalidInputError
from mapping import _o3d
from mapping._cloud import transform, voxel_filter
from mapping._image import BoolArray
from mapping._validate import check_points, check_positive

#: A self filter: ``(cloud_index, points_world (N, 3)) -> keep (N,) bool``.
SelfFilter = Callable[[int, FloatArray], BoolArray]

STATIC, MOVING, DROPPED = 0, 1, -1


@dataclass(frozen=True, slots=True, eq=False)
class LinkBox:
    """A robot link approximated by an oriented box, for the self filter.

    Attributes
    ----------
    X_world_link : pose of the box centre, world frame.
    half_extents : (3,) metres, along the link frame's axes.
    """

    X_world_link: Pose
    half_extents: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "half_extents", readonly(self.half_extents, (3,), name="half_extents")
        )

    def inside(self, points_world: FloatArray, padding_m: float) -> BoolArray:
        """(N,) bool: points within the box grown by ``padding_m``."""
        local = transform(self.X_world_link.inverse(), points_world)
        return np.asarray(np.all(np.abs(local) <= self.half_extents + padding_m, axis=1))


@dataclass(frozen=True, slots=True, eq=False)
class LinkSphere:
    """A robot link approximated by a sphere (centre world frame, radius metres)."""

    centre_world: FloatArray
    radius_m: float

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "centre_world", readonly(self.centre_world, (3,), name="centre_world")
        )

    def inside(self, points_world: FloatArray, padding_m: float) -> BoolArray:
        """(N,) bool: points within the sphere grown by ``padding_m``."""
        d = np.linalg.norm(np.asarray(points_world) - self.centre_world, axis=1)
        return np.asarray(d <= self.radius_m + padding_m)


def link_shape_filter(
    shapes_per_cloud: Sequence[Sequence[LinkBox | LinkSphere]], *, padding_m: float = 0.02
) -> SelfFilter:
    """A self filter from the robot's link shapes at each cloud's time.

    Parameters
    ----------
    shapes_per_cloud : for cloud i, the robot's link boxes / spheres when it was taken
        (from the robot model and joint state at that time).
    padding_m : shapes are grown by this margin (calibration and noise), metres.
    """
    shapes = [list(s) for s in shapes_per_cloud]

    def keep(index: int, points_world: FloatArray) -> BoolArray:
        mask = np.ones(len(points_world), dtype=bool)
        for shape in shapes[index]:
            mask &= ~shape.inside(points_world, padding_m)
        return mask

    return keep


@dataclass(frozen=True, slots=True, eq=False)
class ReconstructedPart:
    """The moving part of an articulated object as a point cloud in its object frame.

    Attributes
    ----------
    points_object : (N, 3) float64, metres, object frame (by default the gripper's frame
        at grasp, i.e. the handle frame: the part is rigid in it).
    bbox_min, bbox_max : (3,) metres, axis-aligned bounding box in the object frame.
    checksum : SHA-256 (hex) of the points as little-endian float32, row-major.
    """

    points_object: FloatArray = field(repr=False)
    bbox_min: FloatArray
    bbox_max: FloatArray
    checksum: str

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "points_object", readonly(self.points_object, (-1, 3), name="points_object")
        )
        object.__setattr__(self, "bbox_min", readonly(self.bbox_min, (3,), name="bbox_min"))
        object.__setattr__(self, "bbox_max", readonly(self.bbox_max, (3,), name="bbox_max"))

    @property
    def point_count(self) -> int:
        """Number of points."""
        return int(self.points_object.shape[0])

    @classmethod
    def from_points(cls, points_object: npt.ArrayLike) -> ReconstructedPart:
        """Build a part (bounding box and checksum) from (N, 3) points, N >= 1."""
        pts = check_points(points_object, "points_object", min_count=1)
        return cls(pts, pts.min(axis=0), pts.max(axis=0), points_checksum(pts))


def points_checksum(points: FloatArray) -> str:
    """SHA-256 hex digest of (N, 3) points as little-endian float32."""
    data = np.ascontiguousarray(np.asarray(points, dtype="<f4"))
    return hashlib.sha256(data.tobytes()).hexdigest()


@dataclass(frozen=True, slots=True, eq=False)
class Reconstruction:
    """Result of :func:`reconstruct_part`.

    Attributes
    ----------
    part : the moving part in the object frame.
    static_points_world : (M, 3) metres, the points classified static (world frame).
    n_moving, n_static, n_dropped, n_self : point counts after voxel filtering.
    """

    part: ReconstructedPart
    static_points_world: FloatArray = field(repr=False)
    n_moving: int
    n_static: int
    n_dropped: int
    n_self: int


def classify_static_moving(
    clouds_world: Sequence[FloatArray],
    X_world_gripper: Sequence[Pose],
    *,
    sigma_m: float = 0.005,
    tau: float = 0.15,
    prior_ratio: float = 1.5,
) -> list[npt.NDArray[np.int8]]:
    """The seed's maximum-likelihood static-vs-moving classification of points.

    Every point of cloud i is compared with the union of all other clouds twice: in the
    world frame (the static hypothesis) and with every cloud mapped into the gripper frame
    by its inverse gripper pose (the moving hypothesis). The likelihood of each hypothesis
    is the Gaussian RBF support ``sum exp(-d^2 / (2 sigma^2))`` over neighbours within
    ``3 sigma`` (its K + 2 nearest, KD-tree), averaged over the other clouds. The point
    takes the more likely label, with a prior for static: moving only if its moving support
    exceeds ``prior_ratio`` x its static support (surfaces parallel to a translation, such
    as the floor under a drawer, are supported in both frames and must stay static); if
    both supports are below ``tau`` it is dropped (seen too rarely to decide).

    Parameters
    ----------
    clouds_world : K clouds (N_i, 3) float, metres, world frame; K >= 2.
    X_world_gripper : K gripper poses, the i-th at the time of cloud i.
    sigma_m : sensor noise, metres.
    tau : least support to keep a point.
    prior_ratio : how much more likely moving must be than static, >= 1.

    Returns
    -------
    K int8 arrays (N_i,): 0 static, 1 moving, -1 dropped.
    """
    if len(clouds_world) != len(X_world_gripper) or len(clouds_world) < 2:
        raise InvalidInputError(
            "need K >= 2 clouds and as many gripper poses "
            f"(got {len(clouds_world)} clouds and {len(X_world_gripper)} poses)"
        )
    sigma = check_positive(sigma_m, "sigma_m")
    if not prior_ratio >= 1.0:
        raise InvalidInputError(f"prior_ratio must be >= 1 (got {prior_ratio})")
    clouds = [check_points(c, f"clouds_world[{i}]") for i, c in enumerate(clouds_world)]
    ids = np.concatenate([np.full(len(c), i) for i, c in enumerate(clouds)])
    world = np.concatenate(clouds)
    gripper = np.concatenate(
        [transform(X.inverse(), c) for X, c in zip(X_world_gripper, clouds, strict=True)]
    )
    if len(world) == 0:
        return [np.zeros(0, dtype=np.int8) for _ in clouds]
    k = min(len(world), len(clouds) + 2)
    static = _support(world, ids, sigma, k) / (len(clouds) - 1)
    moving = _support(gripper, ids, sigma, k) / (len(clouds) - 1)
    labels = np.where(moving > prior_ratio * static, MOVING, STATIC).astype(np.int8)
    labels[np.maximum(static, moving) < tau] = DROPPED
    return list(np.split(labels, np.cumsum([len(c) for c in clouds])[:-1]))


def _support(points: FloatArray, ids: npt.NDArray[np.int64], sigma: float, k: int) -> FloatArray:
    """RBF support of each point from its ``k`` nearest points of *other* clouds."""
    tree = cKDTree(points)
    dist, idx = tree.query(points, k=k, distance_upper_bound=3 * sigma, workers=-1)
    valid = np.isfinite(dist)
    idx = np.where(valid, idx, 0)
    other = valid & (ids[idx] != ids[:, None])
    w = np.where(other, np.exp(-(np.where(valid, dist, 0.0) ** 2) / (2 * sigma**2)), 0.0)
    return np.asarray(np.sum(w, axis=1), dtype=np.float64)


def reconstruct_part(
    clouds_world: Sequence[npt.ArrayLike],
    X_world_gripper: Sequence[Pose],
    *,
    sigma_m: float = 0.005,
    tau: float = 0.15,
    voxel_size_m: float = 0.015,
    roi_radius_m: float = 0.5,
    prior_ratio: float = 1.5,
    self_filter: SelfFilter | None = None,
    X_gripper_object: Pose | None = None,
    grasp_radius_m: float | None = 0.1,
) -> Reconstruction:
    """Reconstruct the moving part from clouds recorded while the gripper moved it.

    Each cloud is cropped to the gripper path's bounding box grown by ``roi_radius_m``,
    voxel filtered, passed
    through the self filter (the robot's own links removed), then classified by
    :func:`classify_static_moving`. The moving points of all clouds, mapped into the
    gripper frame and then into the object frame, are voxel filtered once more.

    Parameters
    ----------
    clouds_world : K >= 2 clouds (N_i, 3), metres, world frame.
    X_world_gripper : the gripper pose at each cloud (forward kinematics).
    sigma_m, tau, prior_ratio : see :func:`classify_static_moving`.
    voxel_size_m : resolution of the clouds and of the part, metres.
    roi_radius_m : margin of the region of interest around the gripper path, metres.
    self_filter : removes the robot's own points (see :func:`link_shape_filter`).
    X_gripper_object : pose of the object frame in the gripper frame (default identity:
        the object frame is the grasp frame).
    grasp_radius_m : keep only the moving points connected (Euclidean clusters of
        2.5 x ``voxel_size_m``) to a point within this distance of the grasp: the part is
        the body the gripper holds. None keeps every moving point.

    Raises
    ------
    DegenerateDataError
        If no point is classified as moving.
    """
    if len(clouds_world) != len(X_world_gripper) or len(clouds_world) < 2:
        raise InvalidInputError(
            "need K >= 2 clouds and as many gripper poses "
            f"(got {len(clouds_world)} clouds and {len(X_world_gripper)} poses)"
        )
    voxel = check_positive(voxel_size_m, "voxel_size_m")
    check_positive(roi_radius_m, "roi_radius_m")
    path = np.array([X.position for X in X_world_gripper])
    box_lo, box_hi = path.min(axis=0) - roi_radius_m, path.max(axis=0) + roi_radius_m
    clouds: list[FloatArray] = []
    n_self = 0
    for i, c in enumerate(clouds_world):
        pts = check_points(c, f"clouds_world[{i}]")
        inside = np.all((pts >= box_lo) & (pts <= box_hi), axis=1)
        pts = voxel_filter(pts[inside], voxel)
        if self_filter is not None:
            keep = np.asarray(self_filter(i, pts), dtype=bool)
            if keep.shape != (len(pts),):
                raise InvalidInputError(
                    f"self_filter must return a ({len(pts)},) bool mask (got {keep.shape})"
                )
            n_self += int(np.count_nonzero(~keep))
            pts = pts[keep]
        clouds.append(pts)
    labels = classify_static_moving(
        clouds, X_world_gripper, sigma_m=sigma_m, tau=tau, prior_ratio=prior_ratio
    )
    moving = [
        transform(X.inverse(), c[lab == MOVING])
        for X, c, lab in zip(X_world_gripper, clouds, labels, strict=True)
    ]
    moving_gripper = np.concatenate(moving)
    if len(moving_gripper) == 0:
        raise DegenerateDataError("no point moved with the gripper: nothing to reconstruct")
    part_gripper = voxel_filter(moving_gripper, voxel)
    if grasp_radius_m is not None:
        part_gripper = _connected_to_grasp(part_gripper, 2.5 * voxel, grasp_radius_m)
        if len(part_gripper) == 0:
            raise DegenerateDataError(
                f"no moving point lies within {grasp_radius_m} m of the grasp: nothing to "
                "reconstruct"
            )
    X_go = Pose.identity() if X_gripper_object is None else X_gripper_object
    part = ReconstructedPart.from_points(transform(X_go.inverse(), part_gripper))
    all_labels = np.concatenate(labels)
    static = np.concatenate([c[lab == STATIC] for c, lab in zip(clouds, labels, strict=True)])
    return Reconstruction(
        part=part,
        static_points_world=static,
        n_moving=int(np.count_nonzero(all_labels == MOVING)),
        n_static=int(np.count_nonzero(all_labels == STATIC)),
        n_dropped=int(np.count_nonzero(all_labels == DROPPED)),
        n_self=n_self,
    )


def _connected_to_grasp(points: FloatArray, link_m: float, grasp_radius_m: float) -> FloatArray:
    """The points of the Euclidean clusters that reach within ``grasp_radius_m`` of 0."""
    if len(points) == 0:
        return points
    pairs = cKDTree(points).query_pairs(link_m, output_type="ndarray")
    graph = coo_matrix(
        (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(points), len(points))
    )
    _, comp = connected_components(graph, directed=False)
    near = np.linalg.norm(points, axis=1) <= grasp_radius_m
    return points[np.isin(comp, np.unique(comp[near]))]


def mesh_part(
    part: ReconstructedPart,
    *,
    radius_m: float = 0.015,
    viewpoint_object: npt.ArrayLike = (1.0, 0.0, 0.0),
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """Triangle mesh of a part (ball pivoting, open3d), object frame.

    Parameters
    ----------
    radius_m : ball radius (also 2x and 4x), metres; about the part's voxel size.
    viewpoint_object : (3,) metres, object frame; normals are turned towards it (default
        1 m along the grasp frame's x axis, the side the robot saw the part from).

    Returns
    -------
    vertices : (V, 3) metres;  triangles : (T, 3) int64 vertex indices.
    """
    check_positive(radius_m, "radius_m")
    if part.point_count < 3:
        raise DegenerateDataError(f"a mesh needs >= 3 points (got {part.point_count})")
    vp = readonly(viewpoint_object, (3,), name="viewpoint_object")
    return _o3d.mesh_from_points(np.array(part.points_object), radius_m=radius_m, viewpoint=vp)


@dataclass(frozen=True, slots=True)
class PartFiles:
    """PLY files of a part and their SHA-256 digests (for ``am:ReconstructedPart``)."""

    cloud_path: Path
    mesh_path: Path
    cloud_sha256: str
    mesh_sha256: str


def save_part(
    part: ReconstructedPart, directory: str | Path, name: str, *, mesh_radius_m: float = 0.015
) -> PartFiles:
    """Write ``<name>.cloud.ply`` and ``<name>.mesh.ply`` (binary, object frame).

    Raises
    ------
    InvalidInputError
        If ``name`` is empty or contains a path separator.
    OSError
        If the files cannot be written.
    """
    if not name or "/" in name or "\\" in name or name in {".", ".."}:
        raise InvalidInputError(f"name must be a plain file stem (got {name!r})")
    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    vertices, triangles = mesh_part(part, radius_m=mesh_radius_m)
    cloud_path = folder / f"{name}.cloud.ply"
    mesh_path = folder / f"{name}.mesh.ply"
    _o3d.write_ply_cloud(cloud_path, np.array(part.points_object))
    _o3d.write_ply_mesh(mesh_path, vertices, triangles)
    return PartFiles(cloud_path, mesh_path, _file_sha256(cloud_path), _file_sha256(mesh_path))


def load_part(path: str | Path) -> ReconstructedPart:
    """Read a part from its PLY point cloud (as written by :func:`save_part`)."""
    points = _o3d.read_ply_cloud(Path(path))
    if len(points) == 0:
        raise DegenerateDataError(f"{path} holds no points")
    return ReconstructedPart.from_points(points)


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True, slots=True, eq=False)
class OpeningEstimate:
    """Result of :func:`estimate_opening`.

    Attributes
    ----------
    q : configuration, metres (prismatic) or radians (revolute).
    score : in [0, 1], mean RBF support of the part's points by the cloud at ``q``.
    X_world_object : the part's pose at ``q``.
    """

    q: float
    score: float
    X_world_object: Pose


def estimate_opening(
    points_world: npt.ArrayLike,
    part: ReconstructedPart,
    X_world_object_at: Callable[[float], Pose],
    q_range: tuple[float, float],
    *,
    sigma_m: float = 0.005,
    coarse_steps: int = 81,
    max_part_points: int = 3000,
) -> OpeningEstimate:
    """Current opening of a known part from one new cloud.

    Searches the configuration along the object's model: for each q the part is placed at
    ``X_world_object_at(q)`` and scored by the mean Gaussian support of its points by the
    cloud (nearest neighbour, KD-tree); a coarse grid of ``coarse_steps`` is refined by a
    bounded scalar search around the best cell.

    Parameters
    ----------
    points_world : (N, 3) metres, world frame: the new cloud.
    part : the reconstructed part (object frame).
    X_world_object_at : configuration -> pose of the object frame in the world (e.g. the
        learned model's ``forward`` composed with the grasp offset).
    q_range : (q_min, q_max) to search, metres or radians.
    sigma_m : sensor noise, metres.
    max_part_points : the part is subsampled (evenly, deterministic) to this many points.
    """
    pts = check_points(points_world, "points_world", min_count=1)
    sigma = check_positive(sigma_m, "sigma_m")
    lo, hi = float(q_range[0]), float(q_range[1])
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise InvalidInputError(f"q_range must be finite with min < max (got {q_range})")
    if coarse_steps < 3:
        raise InvalidInputError(f"coarse_steps must be >= 3 (got {coarse_steps})")
    obj = np.array(part.points_object)
    if len(obj) > max_part_points:
        obj = obj[np.linspace(0, len(obj) - 1, max_part_points).astype(np.int64)]
    # only points near the part's swept volume matter
    centres = np.array([X_world_object_at(q).position for q in np.linspace(lo, hi, 9)])
    reach = float(np.max(np.linalg.norm(obj, axis=1))) + 0.05
    near, _ = cKDTree(centres).query(pts, k=1, distance_upper_bound=reach + 0.1)
    tree = cKDTree(pts[np.isfinite(near)] if np.any(np.isfinite(near)) else pts)

    def score(q: float) -> float:
        placed = transform(X_world_object_at(float(q)), obj)
        d, _ = tree.query(placed, k=1, distance_upper_bound=3 * sigma)
        w = np.where(
            np.isfinite(d), np.exp(-(np.where(np.isfinite(d), d, 0.0) ** 2) / (2 * sigma**2)), 0.0
        )
        return float(np.mean(w))

    grid = np.linspace(lo, hi, coarse_steps)
    scores = np.array([score(q) for q in grid])
    best = int(np.argmax(scores))
    step = grid[1] - grid[0]
    a, b = max(lo, grid[best] - step), min(hi, grid[best] + step)
    res = minimize_scalar(
        lambda q: -score(q), bounds=(a, b), method="bounded", options={"xatol": 1e-4}
    )
    q_best, s_best = (float(res.x), -float(res.fun))
    if s_best < scores[best]:
        q_best, s_best = float(grid[best]), float(scores[best])
    return OpeningEstimate(q_best, s_best, X_world_object_at(q_best))
