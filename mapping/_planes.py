"""RANSAC plane segmentation of a (fused) cloud and classification into room planes."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal, cast

import numpy as np
import numpy.typing as npt
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError, cKDTree

from articulation import FloatArray, Pose, readonly
from articulation.errors import DegenerateDataError, InvalidInputError
from mapping._cloud import estimate_normals, fuse_frames
from mapping._validate import check_points, check_positive

PlaneKind = Literal["floor", "ceiling", "wall", "front", "surface", "vertical", "unclassified"]
_UP = np.array([0.0, 0.0, 1.0])
#: |normal . up| above this: horizontal plane; below ``_VERTICAL_SIN``: vertical plane.
_HORIZONTAL_COS = float(np.cos(np.deg2rad(10.0)))
_VERTICAL_SIN = float(np.sin(np.deg2rad(10.0)))


def plane_frame(normal: FloatArray, origin: FloatArray) -> Pose:
    """Frame of a plane: x = normal, z = world up projected into the plane, y = z x x.

    For a horizontal plane (normal along up) z is world x projected instead.
    """
    n = normal / np.linalg.norm(normal)
    ref = _UP if abs(float(n @ _UP)) < 0.9 else np.array([1.0, 0.0, 0.0])
    z = ref - (ref @ n) * n
    z /= np.linalg.norm(z)
    y = np.cross(z, n)
    R = np.column_stack([n, y, z])
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = origin
    return Pose.from_matrix(M)


@dataclass(frozen=True, slots=True, eq=False)
class ScenePlane:
    """A bounded planar patch of the scene, ``{x : normal . x = offset}``.

    Attributes
    ----------
    kind : "floor" | "ceiling" | "wall" | "front" | "surface" (other horizontal, e.g. a
        counter top) | "vertical" (other vertical) | "unclassified".
    normal : (3,) unit vector, world frame, pointing to the side the sensor saw.
    offset : float, metres; the plane holds the points x with ``normal . x = offset``.
    polygon_world : (M, 3) float64, metres, world frame; convex bounding polygon of the
        patch's inliers, counter-clockwise seen from the normal side.
    extent : (2,) float64, metres; (width, height) of the polygon's bounding box along the
        plane axes y (horizontal) and z (up, in the plane).
    n_points : number of inlier points supporting the patch.
    X_world_plane : plane frame (x = normal, z = up in the plane, origin at the centre of
        the polygon's bounding box).
    polygon_plane : (M, 2) float64, metres; the polygon in plane coordinates (y, z).
    """

    kind: PlaneKind
    normal: FloatArray
    offset: float
    polygon_world: FloatArray
    extent: FloatArray
    n_points: int
    X_world_plane: Pose = field(repr=False)
    polygon_plane: FloatArray = field(repr=False)

    def __post_init__(self) -> None:
        n = readonly(self.normal, (3,), name="normal")
        norm = float(np.linalg.norm(n))
        if abs(norm - 1.0) > 1e-6:
            raise InvalidInputError(f"normal must be a unit vector (got norm {norm:.6g})")
        object.__setattr__(self, "normal", n)
        object.__setattr__(self, "offset", float(self.offset))
        object.__setattr__(
            self, "polygon_world", readonly(self.polygon_world, (-1, 3), name="polygon_world")
        )
        object.__setattr__(self, "extent", readonly(self.extent, (2,), name="extent"))
        object.__setattr__(
            self, "polygon_plane", readonly(self.polygon_plane, (-1, 2), name="polygon_plane")
        )

    @classmethod
    def from_polygon(
        cls, kind: PlaneKind, normal: npt.ArrayLike, polygon_world: npt.ArrayLike, n_points: int
    ) -> ScenePlane:
        """Build a patch from its unit normal and (M, 3) polygon vertices (M >= 3)."""
        n = np.asarray(normal, dtype=np.float64)
        n = n / np.linalg.norm(n)
        poly = check_points(polygon_world, "polygon_world", min_count=3)
        return _patch_from_points(kind, n, poly, n_points)

    def with_kind(self, kind: PlaneKind) -> ScenePlane:
        """The same patch with another kind (a ``FrontPlane`` when kind is "front")."""
        ctor = FrontPlane if kind == "front" else ScenePlane
        return ctor(
            kind,
            self.normal,
            self.offset,
            self.polygon_world,
            self.extent,
            self.n_points,
            self.X_world_plane,
            self.polygon_plane,
        )

    def signed_distance(self, points_world: FloatArray) -> FloatArray:
        """(N,) metres; positive on the normal side (towards the sensor)."""
        return np.asarray(points_world, dtype=np.float64) @ self.normal - self.offset

    def to_plane(self, points_world: FloatArray) -> FloatArray:
        """(N, 3) coordinates (d, y, z) of world points in the plane frame, metres."""
        X = self.X_world_plane
        R = X.rotation_matrix()
        return (np.asarray(points_world, dtype=np.float64) - X.position) @ R

    def from_plane(self, points_plane: FloatArray) -> FloatArray:
        """(N, 3) world points from plane-frame coordinates (d, y, z)."""
        X = self.X_world_plane
        return np.asarray(points_plane, dtype=np.float64) @ X.rotation_matrix().T + X.position

    def contains(self, points_world: FloatArray, *, margin_m: float = 0.0) -> npt.NDArray[np.bool_]:
        """(N,) bool: the point's projection on the plane lies inside the polygon.

        ``margin_m`` > 0 shrinks the polygon by that distance, < 0 grows it.
        """
        yz = self.to_plane(points_world)[:, 1:]
        return polygon_contains(self.polygon_plane, yz, margin_m=margin_m)


@dataclass(frozen=True, slots=True, eq=False)
class FrontPlane(ScenePlane):
    """A furniture front: a vertical patch in front of, and parallel to, a wall.

    Same attributes as :class:`ScenePlane` with ``kind == "front"``.
    """


@dataclass(frozen=True, slots=True, eq=False)
class SceneLayout:
    """Planes of a room scan by kind.

    Attributes
    ----------
    floor, ceiling : the patch, or None when not seen.
    walls, fronts, surfaces, others : tuples of patches (``others``: vertical planes that are
        neither walls nor fronts, kind "vertical", and oblique ones, kind "unclassified").
    """

    floor: ScenePlane | None
    ceiling: ScenePlane | None
    walls: tuple[ScenePlane, ...]
    fronts: tuple[FrontPlane, ...]
    surfaces: tuple[ScenePlane, ...]
    others: tuple[ScenePlane, ...]

    @property
    def planes(self) -> tuple[ScenePlane, ...]:
        """Every patch, floor and ceiling first."""
        head = tuple(p for p in (self.floor, self.ceiling) if p is not None)
        return head + self.walls + self.fronts + self.surfaces + self.others


def polygon_contains(
    polygon: FloatArray, points_2d: FloatArray, *, margin_m: float = 0.0
) -> npt.NDArray[np.bool_]:
    """(N,) bool: points (N, 2) inside the convex counter-clockwise polygon (M, 2).

    ``margin_m`` > 0 shrinks the polygon (a point must lie that far inside every edge),
    < 0 grows it. Points inside an axis-aligned rectangle whose corners pass the test are
    inside (the polygon is convex) and skip the per-edge test, which then runs only on the
    points near the border: a hull of many vertices costs about as much as a rectangle.
    """
    pts = np.asarray(points_2d, dtype=np.float64)
    edges = _edges(polygon, margin_m)

    def test(py: FloatArray, pz: FloatArray) -> npt.NDArray[np.bool_]:
        inside = np.ones(len(py), dtype=bool)
        for a0, a1, ey, ez, bound in edges:
            # cross(edge, p - a) / |edge| = signed distance to the edge's line (left = inside)
            inside &= (ey * (pz - a1) - ez * (py - a0)) >= bound
        return inside

    if len(edges) <= 6 or len(pts) < 256:
        return test(pts[:, 0], pts[:, 1])
    poly = np.ascontiguousarray(polygon, dtype=np.float64)
    # the same polygons come back frame after frame (a map's fronts): the box is cached
    inner = _inner_box_cached(poly.tobytes(), poly.shape, float(margin_m))
    if inner is None:
        return test(pts[:, 0], pts[:, 1])
    (y0, z0), (y1, z1) = inner
    py, pz = pts[:, 0], pts[:, 1]
    sure = (py > y0) & (py < y1) & (pz > z0) & (pz < z1)
    inside = sure.copy()
    rest = np.flatnonzero(~sure)
    inside[rest] = test(py[rest], pz[rest])
    return inside


def _edges(
    polygon: npt.ArrayLike, margin_m: float
) -> list[tuple[float, float, float, float, float]]:
    """The polygon's edges of non-zero length as (start y, start z, edge y, edge z, bound):
    a point p is inside an edge's half-plane by ``margin_m`` when
    ``cross(edge, p - start) >= bound`` (``bound`` = ``margin_m`` times the edge's length)."""
    poly = np.asarray(polygon, dtype=np.float64)
    edges = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        ey, ez = float(b[0] - a[0]), float(b[1] - a[1])
        length = float(np.hypot(ey, ez))
        if length >= 1e-12:
            edges.append((float(a[0]), float(a[1]), ey, ez, margin_m * length))
    return edges


@lru_cache(maxsize=256)
def _inner_box_cached(
    polygon_bytes: bytes, shape: tuple[int, ...], margin_m: float
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """:func:`_inner_box` of a polygon given by its bytes (hashable, for the cache)."""
    polygon = np.frombuffer(polygon_bytes, dtype=np.float64).reshape(shape)
    edges = _edges(polygon, margin_m)
    return _inner_box(polygon, edges)


def _inner_box(
    polygon: FloatArray, edges: list[tuple[float, float, float, float, float]]
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """An axis-aligned box inside a convex polygon (each edge's bound with 1 um to spare):
    the polygon's bounding box scaled about the vertices' mean as far as its corners pass."""
    c = polygon.mean(axis=0)
    lo, hi = polygon.min(axis=0) - c, polygon.max(axis=0) - c

    def fits(s: float) -> bool:
        for cy, cz in ((lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])):
            py, pz = c[0] + s * cy, c[1] + s * cz
            for a0, a1, ey, ez, bound in edges:
                if ey * (pz - a1) - ez * (py - a0) < bound + 1e-6 * np.hypot(ey, ez):
                    return False
        return True

    if not fits(1e-3):
        return None
    good, bad = 1e-3, 1.0
    if fits(1.0):
        good = 1.0
    else:
        for _ in range(12):
            mid = (good + bad) / 2
            if fits(mid):
                good = mid
            else:
                bad = mid
    return (c[0] + good * lo[0], c[1] + good * lo[1]), (c[0] + good * hi[0], c[1] + good * hi[1])


def _patch_from_points(
    kind: PlaneKind, normal: FloatArray, inliers: FloatArray, n_points: int
) -> ScenePlane:
    offset = float(np.median(inliers @ normal))
    centroid = inliers.mean(axis=0)
    centroid = centroid - (centroid @ normal - offset) * normal
    X0 = plane_frame(normal, centroid)
    R = X0.rotation_matrix()
    yz = ((inliers - X0.position) @ R)[:, 1:]
    try:
        hull = ConvexHull(yz)
    except (QhullError, ValueError) as exc:
        raise DegenerateDataError(f"plane patch of {len(inliers)} points is degenerate") from exc
    poly = yz[hull.vertices]  # scipy returns 2D hull vertices counter-clockwise
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    centre = (lo + hi) / 2
    origin = X0.position + R[:, 1] * centre[0] + R[:, 2] * centre[1]
    X = Pose.from_matrix(np.block([[R, origin[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    poly_local = poly - centre
    polygon_world = origin + poly_local[:, :1] * R[:, 1] + poly_local[:, 1:] * R[:, 2]
    ctor = FrontPlane if kind == "front" else ScenePlane
    return ctor(kind, normal, offset, polygon_world, hi - lo, n_points, X, poly_local)


def _fit_plane(points: FloatArray) -> tuple[FloatArray, float]:
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    n = vt[2]
    return n, float(n @ centroid)


def segment_planes(
    points_world: npt.ArrayLike,
    *,
    viewpoint_world: npt.ArrayLike,
    voxel_size_m: float = 0.02,
    distance_m: float | None = None,
    min_points: int = 200,
    max_planes: int = 30,
    iterations: int = 200,
    rng: np.random.Generator | None = None,
) -> list[ScenePlane]:
    """Segment planes by sequential RANSAC with normal agreement, split into connected patches.

    Parameters
    ----------
    points_world : (N, 3) float, metres, world frame; voxel-filtered at ``voxel_size_m``.
    viewpoint_world : (3,) a sensor position; every normal is turned to face it.
    voxel_size_m : the cloud's resolution; neighbourhood radii are multiples of it.
    distance_m : inlier distance to the plane (default ``voxel_size_m``). A plane found
        later within 2.5 x this of a parallel, larger one is its noise shell and is dropped.
    min_points : smallest accepted plane (and connected patch), in points.
    max_planes : stop after this many RANSAC planes.
    iterations : RANSAC hypotheses per plane.
    rng : generator for the minimal samples (default: seeded with 0, deterministic).

    Returns
    -------
    Patches with kind "unclassified", largest first; see :func:`classify_planes`.
    """
    pts = check_points(points_world, "points_world")
    voxel = check_positive(voxel_size_m, "voxel_size_m")
    vp = readonly(viewpoint_world, (3,), name="viewpoint_world")
    dist = voxel if distance_m is None else check_positive(distance_m, "distance_m")
    gen = np.random.default_rng(0) if rng is None else rng
    if len(pts) < max(3, min_points):
        return []
    normals = estimate_normals(pts, radius_m=3 * voxel, viewpoint=vp)
    cos_normal = np.cos(np.deg2rad(25.0))
    remaining = np.arange(len(pts))
    patches: list[ScenePlane] = []
    groups: list[tuple[FloatArray, float, FloatArray]] = []
    found: list[tuple[FloatArray, float]] = []
    for _ in range(max_planes):
        if len(remaining) < min_points:
            break
        sub = remaining if len(remaining) <= 4000 else gen.choice(remaining, 4000, replace=False)
        best_score, best_plane = -1, None
        for _ in range(iterations):
            i, j, k = gen.choice(len(sub), 3, replace=False)
            p0, p1, p2 = pts[sub[i]], pts[sub[j]], pts[sub[k]]
            n = np.cross(p1 - p0, p2 - p0)
            nn = float(np.linalg.norm(n))
            if nn < 1e-9:
                continue
            n /= nn
            d = np.abs(pts[sub] @ n - n @ p0)
            score = int(np.count_nonzero((d < dist) & (np.abs(normals[sub] @ n) > cos_normal)))
            if score > best_score:
                best_score, best_plane = score, (n, float(n @ p0))
        if best_plane is None:
            break
        n, off = best_plane
        for _ in range(2):  # least-squares refinement on the inliers
            d = np.abs(pts[remaining] @ n - off)
            inl = remaining[(d < dist) & (np.abs(normals[remaining] @ n) > cos_normal)]
            if len(inl) < 3:
                break
            n, off = _fit_plane(pts[inl])
        d = np.abs(pts[remaining] @ n - off)
        mask = (d < dist) & (np.abs(normals[remaining] @ n) > cos_normal)
        inl = remaining[mask]
        if len(inl) < min_points:
            break
        remaining = remaining[~mask]
        if float(n @ (vp - pts[inl].mean(axis=0))) < 0:
            n, off = -n, -off
        shell = any(float(n @ m) > 0.996 and abs(off - o) < 2.5 * dist for m, o in found)
        found.append((n, off))
        if not shell:
            for members in _split_patches(pts[inl], n, cell_m=3 * voxel, min_points=min_points):
                groups.append((*_refit_patch(members, n, off), members))
    for normal, offset, members in _merge_coplanar(groups, offset_m=2.5 * dist, gap_m=2 * voxel):
        projected = members - (members @ normal - offset)[:, None] * normal
        try:
            patches.append(_patch_from_points("unclassified", normal, projected, len(members)))
        except DegenerateDataError:
            continue
    patches.sort(key=lambda p: -p.n_points)
    return patches


def _split_patches(
    inliers: FloatArray, normal: FloatArray, *, cell_m: float, min_points: int
) -> list[FloatArray]:
    """Split one plane's inliers into 8-connected patches on a grid of ``cell_m``; the
    members of each patch of at least ``min_points``."""
    X0 = plane_frame(normal, inliers.mean(axis=0))
    yz = ((inliers - X0.position) @ X0.rotation_matrix())[:, 1:]
    cells = np.floor((yz - yz.min(axis=0)) / cell_m).astype(np.int64)
    grid = np.zeros(tuple(cells.max(axis=0) + 1), dtype=bool)
    grid[cells[:, 0], cells[:, 1]] = True
    labels, count = ndimage.label(grid, structure=np.ones((3, 3)))
    point_labels = labels[cells[:, 0], cells[:, 1]]
    out: list[FloatArray] = []
    for lab in range(1, count + 1):
        members = inliers[point_labels == lab]
        if len(members) >= min_points:
            out.append(members)
    return out


#: A patch refits its own plane when both its in-plane extents reach this (metres); a thin
#: strip (a plinth's face) keeps the plane it was found on, its tilt being ill-defined.
REFIT_MIN_EXTENT_M = 0.2
#: ... and when its own plane is turned from the one it was found on by more than the first
#: and at most the second of these (degrees).
REFIT_TURN_DEG = (2.0, 10.0)


def _refit_patch(
    members: FloatArray, normal: FloatArray, offset: float
) -> tuple[FloatArray, float]:
    """The plane of one connected patch: the RANSAC plane, or the patch's own.

    RANSAC's plane may span two parallel surfaces far from each other (a plinth's face and
    an upper cabinet's front, 0.23 m apart in depth and 2 m in height, fit one plane tilted
    5.5 degrees; the cabinet's front then lies on it only in part and tilted). A patch at
    least ``REFIT_MIN_EXTENT_M`` in both directions whose own least-squares plane turns
    from RANSAC's by more than ``REFIT_TURN_DEG[0]`` (and at most ``REFIT_TURN_DEG[1]``)
    takes its own plane; every other patch keeps the plane it was found on.
    """
    X0 = plane_frame(normal, members.mean(axis=0))
    yz = ((members - X0.position) @ X0.rotation_matrix())[:, 1:]
    if float(np.ptp(yz, axis=0).min()) < REFIT_MIN_EXTENT_M:
        return normal, offset
    n, off = _fit_plane(members)
    if float(n @ normal) < 0:
        n, off = -n, -off
    lo, hi = (np.cos(np.deg2rad(t)) for t in REFIT_TURN_DEG)
    if hi <= float(n @ normal) < lo:
        return n, off
    return normal, offset


def _merge_coplanar(
    groups: list[tuple[FloatArray, float, FloatArray]], *, offset_m: float, gap_m: float
) -> list[tuple[FloatArray, float, FloatArray]]:
    """Merge the patches of one surface that several RANSAC planes shared.

    Each patch took its own plane (:func:`_refit_patch`), so the parts of one surface
    found on different planes (the upper cabinets seen steeply from below, in two or three
    tilted bands) come out on nearly the same plane. Two patches merge when their normals
    lie within 6 degrees, each one's centroid lies within ``offset_m`` of the other's plane
    and their points come within ``gap_m`` of each other; the merged patch takes its own
    least-squares plane when that lies within 10 degrees of the larger patch's (else the
    larger's). ``gap_m`` lies below the patch split's cell, so the patches of one RANSAC
    plane, split for not touching, stay apart.
    """
    out = sorted(groups, key=lambda g: -len(g[2]))
    cos_max = np.cos(np.deg2rad(6.0))
    merged = True
    while merged:
        merged = False
        pairs = [(i, j) for i in range(len(out)) for j in range(i + 1, len(out))]
        for i, j in pairs:
            ni, oi, mi = out[i]
            nj, oj, mj = out[j]
            if float(ni @ nj) < cos_max:
                continue
            if abs(float(mj.mean(axis=0) @ ni) - oi) > offset_m:
                continue
            if abs(float(mi.mean(axis=0) @ nj) - oj) > offset_m:
                continue
            dist, _ = cKDTree(mi).query(mj, k=1, distance_upper_bound=gap_m)
            if not np.any(np.isfinite(dist)):
                continue
            members = np.vstack([mi, mj])
            n, off = _fit_plane(members)
            if float(n @ ni) < 0:
                n, off = -n, -off
            if float(n @ ni) < np.cos(np.deg2rad(10.0)):
                n, off = ni, oi
            out[i] = (n, off, members)
            del out[j]
            merged = True
            break
    return out


def classify_planes(
    planes: list[ScenePlane],
    *,
    viewpoint_world: npt.ArrayLike,
    behind_margin_m: float = 0.05,
    max_front_depth_m: float = 1.2,
    min_wall_height_m: float = 1.0,
) -> SceneLayout:
    """Classify patches into floor, ceiling, walls, furniture fronts and the rest.

    Rules (world z is up):

    - horizontal, facing up: the lowest one below the viewpoint is the floor, others are
      surfaces; horizontal facing down and above the viewpoint: the highest is the ceiling.
    - vertical, at least ``min_wall_height_m`` tall, with no parallel patch behind it: a wall
      (so the scan must see some of the wall, e.g. above or beside the furniture).
    - vertical, parallel to a wall (within 10 degrees) and between ``behind_margin_m`` and
      ``max_front_depth_m`` in front of it: a furniture front. Other vertical: "vertical".

    Parameters
    ----------
    planes : patches from :func:`segment_planes`.
    viewpoint_world : (3,) a sensor position used for the scan.
    """
    vp = readonly(viewpoint_world, (3,), name="viewpoint_world")
    horizontal = [p for p in planes if abs(float(p.normal @ _UP)) > _HORIZONTAL_COS]
    vertical = [p for p in planes if abs(float(p.normal @ _UP)) < _VERTICAL_SIN]
    rest = [p for p in planes if p not in horizontal and p not in vertical]

    ups = sorted((p for p in horizontal if p.normal[2] > 0), key=lambda p: p.offset)
    floor = ups[0] if ups and ups[0].offset < vp[2] - 0.3 else None
    downs = sorted((p for p in horizontal if p.normal[2] < 0), key=lambda p: p.offset)
    # a down-facing plane has offset = -height: the first is the highest
    ceiling = downs[0] if downs and -downs[0].offset > vp[2] else None
    surfaces = [p for p in horizontal if p is not floor and p is not ceiling]

    walls: list[ScenePlane] = []
    candidates: list[ScenePlane] = []
    for p in vertical:
        behind = [
            q
            for q in vertical
            if q is not p
            and float(p.normal @ q.normal) > _HORIZONTAL_COS
            and float(q.signed_distance(p.X_world_plane.position[None, :])[0]) > behind_margin_m
        ]
        if not behind and p.extent[1] >= min_wall_height_m:
            walls.append(p.with_kind("wall"))
        else:
            candidates.append(p)
    fronts: list[FrontPlane] = []
    others: list[ScenePlane] = []
    for p in candidates:
        depths = [
            float(w.signed_distance(p.X_world_plane.position[None, :])[0])
            for w in walls
            if float(p.normal @ w.normal) > _HORIZONTAL_COS
        ]
        if any(behind_margin_m <= d <= max_front_depth_m for d in depths):
            fronts.append(cast(FrontPlane, p.with_kind("front")))
        else:
            others.append(p.with_kind("vertical"))
    return SceneLayout(
        floor=None if floor is None else floor.with_kind("floor"),
        ceiling=None if ceiling is None else ceiling.with_kind("ceiling"),
        walls=tuple(walls),
        fronts=tuple(fronts),
        surfaces=tuple(p.with_kind("surface") for p in surfaces),
        others=tuple(others) + tuple(rest),
    )


def scan_layout(
    frames: Sequence[tuple[npt.ArrayLike, npt.ArrayLike, Pose]],
    *,
    voxel_size_m: float = 0.02,
    max_depth_m: float = 4.0,
    rng: np.random.Generator | None = None,
) -> SceneLayout:
    """Room scan -> planes by kind: fuse, segment and classify in one call.

    Parameters
    ----------
    frames : ``(depth (H, W) metres, K (3, 3), X_world_camera)`` at several head poses.
    voxel_size_m : resolution of the fused cloud, metres.
    max_depth_m : returns beyond this are dropped.
    rng : generator for RANSAC (default seeded with 0).

    The viewpoint used to orient normals is the mean camera position.
    """
    points = fuse_frames(frames, voxel_size_m=voxel_size_m, max_depth_m=max_depth_m)
    viewpoint = np.mean([X.position for _, _, X in frames], axis=0)
    planes = segment_planes(points, viewpoint_world=viewpoint, voxel_size_m=voxel_size_m, rng=rng)
    return classify_planes(planes, viewpoint_world=viewpoint)
