"""Handle detection: a geometric detector on points, a specular one on depth holes."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError, cKDTree

from articulation import FloatArray, Pose, readonly
from articulation.errors import InvalidInputError, NotFoundError
from mapping._cloud import pixel_rays_camera, transform
from mapping._image import box_max, box_min, canny, fit_line_ransac, to_gray
from mapping._planes import ScenePlane, polygon_contains
from mapping._validate import check_depth, check_intrinsics, check_points, check_rgb

HandleKind = Literal["bar", "knob", "lever"]


@dataclass(frozen=True, slots=True, eq=False)
class HandleDetection:
    """A detected handle and its grasp pose.

    Attributes
    ----------
    X_world_handle : grasp pose, world frame. Origin at the handle centre; x = the front's
        outward normal (the gripper approaches along -x); z = the handle's line direction
        (for a knob, up in the front plane), pointing up for mostly vertical handles and
        along the front's +y axis for mostly horizontal ones; y = z x x.
    kind : "bar" | "knob" | "lever", from the geometry (see :func:`classify_handle_kind`).
    length_m : extent along the line, metres.  width_m : extent across it, metres.
    specular : True if found by the specular (depth-hole) detector; then the origin lies a
        nominal ``standoff_m`` in front of the front plane, since the handle's true depth is
        unknown (touch gives it when grasping).
    score : in [0, 1], support of the detection (higher is better).
    points_world : (N, 3) float64, metres, world frame; the cluster (geometric) or the ROI
        points on the front plane inside the hole's convex hull (specular).
    front : the front plane the handle was found on.
    ends : how the low and high end of the line (along z) are fixed to the front
        (:func:`handle_end_states`); ``("unknown", "unknown")`` for specular handles.
    """

    X_world_handle: Pose
    kind: HandleKind
    length_m: float
    width_m: float
    specular: bool
    score: float
    points_world: FloatArray = field(repr=False)
    front: ScenePlane = field(repr=False)
    ends: tuple[EndState, EndState] = ("unknown", "unknown")

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "points_world", readonly(self.points_world, (-1, 3), name="points_world")
        )

    @property
    def position(self) -> FloatArray:
        """(3,) handle centre, metres, world frame."""
        return self.X_world_handle.position

    @property
    def direction(self) -> FloatArray:
        """(3,) unit line direction of the handle, world frame (the pose's z axis)."""
        return self.X_world_handle.rotation_matrix()[:, 2]


EndState = Literal["attached", "free", "unknown"]


def classify_handle_kind(
    along: FloatArray,
    across: FloatArray,
    *,
    knob_max_length_m: float = 0.06,
    ends: tuple[EndState, EndState] | None = None,
    min_rose_m: float = 0.03,
) -> HandleKind:
    """Classify a handle from its points in the front plane, in line coordinates.

    Parameters
    ----------
    along, across : (N,) metres; coordinates of the handle's points along its line and
        across it (both in the front plane, centred).
    ends : how each end of the line is fixed to the front, from depth
        (:func:`handle_end_states`); ``None`` when unknown (a specular handle).
    min_rose_m : smallest width of a lever's rose, metres.

    Rules: short and round (length < ``knob_max_length_m`` and length / width < 1.8) is a
    knob. A handle shorter than 0.25 m is a lever when it is attached at one end only (one
    end seen free of a post, the other not: a lever turns about its one fixing), or when
    one end is much wider than the other (the rose of a lever: at least 1.6 x and
    ``min_rose_m`` wide). Everything else is a bar (fixed at both ends, or not seen).
    """
    lo, hi = np.percentile(along, [2, 98])
    length = float(hi - lo)
    w_lo, w_hi = np.percentile(across, [5, 95])
    width = max(float(w_hi - w_lo), 1e-3)
    if length < knob_max_length_m and length / width < 1.8:
        return "knob"
    if length >= 0.25:
        return "bar"
    if ends is not None and ends.count("free") == 1:
        return "lever"
    if len(along) >= 9:
        edges = np.linspace(lo, hi, 4)
        widths = []
        for a, b in ((edges[0], edges[1]), (edges[2], edges[3])):
            sel = across[(along >= a) & (along <= b)]
            widths.append(float(np.ptp(sel)) if len(sel) >= 3 else 0.0)
        small, large = min(widths), max(widths)
        if large > 1.6 * max(small, 1e-3) and large >= min_rose_m:
            return "lever"
    return "bar"


def handle_end_states(
    along: FloatArray,
    protrusion: FloatArray,
    front_along: FloatArray,
    *,
    post_gap_m: float = 0.003,
    post_fraction: float = 0.42,
    min_post_points: int = 3,
    min_seen_points: int = 8,
) -> tuple[EndState, EndState]:
    """How each end of a handle is fixed to its front: ``"attached"``, ``"free"``, ``"unknown"``.

    A bar stands on a post at each end, a lever on one post at its pivot. A post is the
    part of the handle between the front and the grip: points more than ``post_gap_m``
    closer to the front than the grip's back (the 5th percentile of the protrusion of the
    middle half of the line, where no post stands; ``post_fraction`` of the grip's 90th
    percentile when too few points lie there). An end is attached when at least
    ``min_post_points`` such points lie 5 to 25 mm inside it (not at the end itself:
    the grip's end face, seen from above, reaches down to the front too); it is free
    when (almost) none do there (at most 1, or 0.4 x the other end's) while the front
    itself is seen behind the grip where a post would stand (at least
    ``min_seen_points`` front points 5 to 19 mm inside the end): the camera looks through
    the gap between grip and front there. Otherwise (hidden behind the grip) unknown.

    Parameters
    ----------
    along : (N,) metres; the handle's points along its line (centred).
    protrusion : (N,) metres; their distances out of the front.
    front_along : (M,) metres; points on the front within the handle's footprint (across
        the line within half its width), along the same line.

    Returns
    -------
    (state at the low end of ``along``, state at the high end).
    """
    a = np.asarray(along, dtype=np.float64)
    d = np.asarray(protrusion, dtype=np.float64)
    fa = np.asarray(front_along, dtype=np.float64)
    if len(a) < 3:
        return ("unknown", "unknown")
    lo, hi = np.percentile(a, [2, 98])
    # the grip's back as seen: the lowest points in the middle of the line (no post there)
    middle = np.abs(a - (lo + hi) / 2) < 0.25 * (hi - lo)
    grip = float(np.percentile(d, 90))
    if np.count_nonzero(middle) >= 3:
        back = float(np.percentile(d[middle], 5)) - post_gap_m
    else:
        back = post_fraction * grip
    post = d < back
    counts = []
    for sign, end in ((1.0, float(lo)), (-1.0, float(hi))):
        inner = sign * (a - end)
        n_post = int(np.count_nonzero(post & (inner > 0.005) & (inner < 0.025)))
        f_inner = sign * (fa - end)
        n_seen = int(np.count_nonzero((f_inner > 0.005) & (f_inner < 0.019)))
        counts.append((n_post, n_seen))
    states: list[EndState] = []
    for (n_post, n_seen), (other, _) in zip(counts, counts[::-1], strict=True):
        if n_post <= max(1.0, min(2.0, 0.4 * other)) and n_seen >= min_seen_points:
            states.append("free")
        elif n_post >= min_post_points:
            states.append("attached")
        else:
            states.append("unknown")
    return states[0], states[1]


def combine_handle_kind(detections: Sequence[HandleDetection]) -> HandleKind:
    """One kind for several detections of the same handle (frames from other viewpoints).

    Each end of the line (the poses' low and high end along z, which all detections of a
    handle share) takes the majority of its attached / free votes (a tie: unknown); the
    handle is a lever when exactly one end is free. Without end evidence (every detection
    specular, or every end hidden) the kind of the first detection (the best) is kept;
    a knob stays a knob when most detections call it one.

    Raises
    ------
    InvalidInputError
        If ``detections`` is empty.
    """
    if not detections:
        raise InvalidInputError("combine_handle_kind needs at least one detection (got none)")
    kinds = [d.kind for d in detections]
    if kinds.count("knob") * 2 > len(kinds):
        return "knob"
    states = []
    for end in (0, 1):
        votes = [d.ends[end] for d in detections if not d.specular]
        attached, free = votes.count("attached"), votes.count("free")
        states.append("free" if free > attached else "attached" if attached > free else "unknown")
    if all(d.specular for d in detections) or states == ["unknown", "unknown"]:
        return detections[0].kind
    if states.count("free") == 1:
        return "lever"
    return "bar"


def _handle_pose(front: ScenePlane, centre_world: FloatArray, dir_plane: FloatArray) -> Pose:
    """Grasp pose from a centre and an in-plane (y, z) line direction."""
    R_plane = front.X_world_plane.rotation_matrix()
    x = R_plane[:, 0]
    dy, dz = float(dir_plane[0]), float(dir_plane[1])
    if (abs(dz) >= abs(dy) and dz < 0) or (abs(dz) < abs(dy) and dy < 0):
        dy, dz = -dy, -dz
    z = R_plane[:, 1] * dy + R_plane[:, 2] * dz
    z /= np.linalg.norm(z)
    y = np.cross(z, x)
    M = np.eye(4)
    M[:3, :3] = np.column_stack([x, y, z])
    M[:3, 3] = centre_world
    return Pose.from_matrix(M)


def _line_frame(
    yz: FloatArray,
    tolerance: float,
    rng: np.random.Generator,
    knob_max_length_m: float,
    ends: Callable[[FloatArray, FloatArray, FloatArray], tuple[EndState, EndState]] | None = None,
) -> tuple[FloatArray, float, float, HandleKind, tuple[EndState, EndState]]:
    """(direction (2,), length, width, kind, end states) of a handle's in-plane points.

    ``ends(centre, direction, width)`` gives the end states (low, high along the
    direction) when the handle has depth.
    """
    centre, direction, _ = fit_line_ransac(yz, tolerance=tolerance, rng=rng)
    rel = yz - centre
    along = rel @ direction
    across = rel @ np.array([-direction[1], direction[0]])
    lo, hi = np.percentile(along, [2, 98])
    w_lo, w_hi = np.percentile(across, [5, 95])
    states: tuple[EndState, EndState] = ("unknown", "unknown")
    if ends is not None:
        states = ends(centre, direction, np.array(float(w_hi - w_lo)))
    kind = classify_handle_kind(
        along, across, knob_max_length_m=knob_max_length_m, ends=None if ends is None else states
    )
    if kind == "knob":
        direction = np.array([0.0, 1.0])  # a knob has no line: use up in the plane
    return direction, float(hi - lo), float(w_hi - w_lo), kind, states


class _FrontPoints:
    """A front's own points in one cloud, in plane coordinates (computed on first use)."""

    def __init__(self, front: ScenePlane, points_world: Callable[[], FloatArray]) -> None:
        self._front, self._points = front, points_world
        self._yz: FloatArray | None = None

    def near(self, centre: FloatArray, reach: float, boxes: Sequence[_Box]) -> FloatArray:
        """(K, 2) plane (y, z) of the front points within ``reach`` of ``centre`` in y and z
        and inside one of the axis-aligned ``boxes`` (centre (2,), half extents (2,))."""
        if self._yz is None:
            self._yz = self._front.to_plane(self._points())[:, 1:]
        fyz = np.asarray(self._yz)
        box = (np.abs(fyz[:, 0] - centre[0]) < reach) & (np.abs(fyz[:, 1] - centre[1]) < reach)
        sel = fyz[box]
        return np.asarray(sel[_in_boxes(sel, boxes)])

    def states(
        self,
        yz: FloatArray,
        protrusion: FloatArray,
        centre: FloatArray,
        direction: FloatArray,
        width: FloatArray,
    ) -> tuple[EndState, EndState]:
        """End states (:func:`handle_end_states`) of a cluster (in-plane ``yz``) on its line."""
        along = (yz - centre) @ direction
        if len(along) < 3:
            return handle_end_states(along, protrusion, np.zeros(0))
        # only front points near the cluster can lie where its posts would stand, and of
        # those handle_end_states counts only the ones 5 to 19 mm inside either end of the
        # line and within half the width across it: two small boxes around those strips
        reach = float(np.max(np.linalg.norm(yz - centre, axis=1), initial=0.0))
        half = max(float(width) / 2, 0.005)
        reach += 0.03 + half
        perp = np.array([-direction[1], direction[0]])
        lo, hi = np.percentile(along, [2, 98])
        boxes = []
        for a0, a1 in ((lo + 0.005, lo + 0.019), (hi - 0.019, hi - 0.005)):
            mid = centre + direction * (a0 + a1) / 2
            ext = np.abs(direction) * ((a1 - a0) / 2 + 1e-3) + np.abs(perp) * (half + 1e-3)
            boxes.append((mid, ext))
        rel_f = self.near(centre, reach, boxes) - centre
        foot = np.abs(rel_f @ perp) < half
        return handle_end_states(along, protrusion, rel_f[foot] @ direction)


_Box = tuple[FloatArray, FloatArray]


def _in_boxes(yz: FloatArray, boxes: Sequence[_Box]) -> npt.NDArray[np.bool_]:
    """(N,) bool: the (y, z) points inside one of the axis-aligned boxes."""
    inside = np.zeros(len(yz), dtype=bool)
    for mid, ext in boxes:
        inside |= (np.abs(yz[:, 0] - mid[0]) < ext[0]) & (np.abs(yz[:, 1] - mid[1]) < ext[1])
    return inside


class _DepthFrontPoints(_FrontPoints):
    """A front's own points in a depth frame, back-projected only where a cluster needs them.

    The same points as :class:`_FrontPoints` over the frame's whole cloud: those of the
    pixels whose back-projection lies within ``band_m`` of the plane, in the boxes asked
    for (each box, ``band_m`` deep on either side of the plane, projects inside a pixel
    window).
    """

    def __init__(self, front: ScenePlane, frame: _DepthCloud, band_m: float) -> None:
        super().__init__(front, lambda: np.zeros((0, 3)))
        self._frame, self._band = frame, band_m

    def near(self, centre: FloatArray, reach: float, boxes: Sequence[_Box]) -> FloatArray:
        front = self._front
        pixels = np.zeros(self._frame.depth.shape, dtype=bool)
        for mid, ext in boxes:
            corners = np.array(
                [
                    [d, mid[0] + sy * ext[0], mid[1] + sz * ext[1]]
                    for d in (-self._band, self._band)
                    for sy in (-1.0, 1.0)
                    for sz in (-1.0, 1.0)
                ]
            )
            window = self._frame.window(front.from_plane(corners))
            if window is not None:
                pixels[window] = True
        everything = (slice(None), slice(None))
        idx = np.flatnonzero(pixels.reshape(-1) & np.isfinite(self._frame.depth.reshape(-1)))
        pts = self._frame.at(everything, idx)
        pts = pts[np.abs(pts @ front.normal - front.offset) < self._band]
        fyz = front.to_plane(pts)[:, 1:]
        inside = (np.abs(fyz[:, 0] - centre[0]) < reach) & (np.abs(fyz[:, 1] - centre[1]) < reach)
        return np.asarray(fyz[inside & _in_boxes(fyz, boxes)])


class _DepthCloud:
    """One depth frame's cloud, back-projected by pixel window (row-major pixel order).

    The points of a window are those :func:`depth_to_points_world` gives for its pixels,
    computed by the same products, so a window's points equal the whole cloud's there.
    """

    def __init__(self, depth: FloatArray, K: FloatArray, X_world_camera: Pose) -> None:
        self.depth, self.K, self.X = depth, K, X_world_camera
        self.rays = pixel_rays_camera(K, depth.shape)
        self.R_T = X_world_camera.rotation_matrix().T
        self.origin = X_world_camera.position

    def window(self, corners_world: FloatArray) -> tuple[slice, slice] | None:
        """The pixel window (rows, columns) holding the projection of a convex body given by
        its corners (N, 3), world frame; the whole image when the body reaches behind the
        camera; None when it lies wholly behind it or outside the image."""
        cam = (corners_world - self.origin) @ self.R_T.T
        z = cam[:, 2]
        h, w = self.depth.shape
        if np.all(z <= 1e-3):
            return None
        if np.any(z <= 1e-3):
            return slice(0, h), slice(0, w)
        u = self.K[0, 0] * cam[:, 0] / z + self.K[0, 2]
        v = self.K[1, 1] * cam[:, 1] / z + self.K[1, 2]
        u0, u1 = max(0, int(np.floor(u.min())) - 1), min(w, int(np.ceil(u.max())) + 2)
        v0, v1 = max(0, int(np.floor(v.min())) - 1), min(h, int(np.ceil(v.max())) + 2)
        if u0 >= u1 or v0 >= v1:
            return None
        return slice(v0, v1), slice(u0, u1)

    def at(self, window: tuple[slice, slice], idx: npt.NDArray[np.intp]) -> FloatArray:
        """(N, 3) world points of the given flat indices of a window (valid pixels)."""
        if len(idx) == 0:
            return np.zeros((0, 3))
        rays = self.rays[window].reshape(-1, 3)[idx]
        out = rays @ self.R_T
        out *= self.depth[window].reshape(-1)[idx, None]
        out += self.origin
        return np.asarray(out)

    def distances(self, window: tuple[slice, slice], front: ScenePlane) -> FloatArray:
        """(h * w,) signed distances of a window's pixels to a front's plane (NaN: no depth),
        to within rounding (a pre-filter; the points themselves give the exact ones)."""
        n_cam = self.R_T @ front.normal
        along = self.rays[window].reshape(-1, 3) @ n_cam
        return np.asarray(
            self.depth[window].reshape(-1) * along + (self.origin @ front.normal - front.offset)
        )


@dataclass(frozen=True, slots=True)
class _GeometricParams:
    h_d: float
    min_offset_m: float
    cluster_radius_m: float
    min_points: int
    min_length_m: float
    max_length_m: float
    max_width_m: float
    line_tolerance_m: float
    min_protrusion_m: float
    max_protrusion_m: float
    max_bar_width_m: float


def _clusters_on_front(
    front: ScenePlane,
    cand_world: FloatArray,
    cand_dist: FloatArray,
    *,
    on_front: _FrontPoints,
    prm: _GeometricParams,
    gen: np.random.Generator,
) -> list[HandleDetection]:
    """The geometric detector on one front, given the points between ``min_offset_m`` and
    ``h_d`` in front of it (world frame, in the cloud's order) and their distances."""
    out: list[HandleDetection] = []
    if len(cand_world) < prm.min_points:
        return out
    local = front.to_plane(cand_world)
    inside = polygon_contains(front.polygon_plane, local[:, 1:])
    cand, cand_world, cand_dist = local[inside], cand_world[inside], cand_dist[inside]
    if len(cand) < prm.min_points:
        return out
    n_comp, comp = _radius_components(cand, prm.cluster_radius_m)
    for c in range(n_comp):
        members = np.flatnonzero(comp == c)
        if len(members) < prm.min_points:
            continue
        yz = cand[members, 1:]
        direction, length, width, kind, ends = _line_frame(
            yz, prm.line_tolerance_m, gen, 0.06, partial(on_front.states, yz, cand_dist[members])
        )
        if not (prm.min_length_m <= length <= prm.max_length_m and width <= prm.max_width_m):
            continue
        if kind == "bar" and width > prm.max_bar_width_m:
            continue
        protrusion = float(np.percentile(cand_dist[members], 90))
        if not prm.min_protrusion_m <= protrusion <= prm.max_protrusion_m:
            continue
        cluster_world = cand_world[members]
        pose = _handle_pose(front, cluster_world.mean(axis=0), direction)
        z_plane = front.X_world_plane.rotation_matrix()[:, 1:].T @ pose.rotation_matrix()[:, 2]
        if float(z_plane @ direction) < 0:  # the pose's line points the other way
            ends = (ends[1], ends[0])
        score = min(1.0, len(members) / 60.0)
        out.append(
            HandleDetection(pose, kind, length, width, False, score, cluster_world, front, ends)
        )
    return out


def _radius_components(points: FloatArray, radius_m: float) -> tuple[int, npt.NDArray[np.int32]]:
    """Euclidean clusters: connected components of the pairs closer than ``radius_m``.

    The graph goes to scipy as CSR built from the pairs directly (a COO graph is converted
    and sorted first, which took longer than the search); the labels are the same.
    """
    n = len(points)
    pairs = cKDTree(points).query_pairs(radius_m, output_type="ndarray")
    order = np.argsort(pairs[:, 0])
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(pairs[:, 0], minlength=n), out=indptr[1:])
    graph = csr_matrix(
        (np.ones(len(pairs)), pairs[order, 1].astype(np.int32), indptr), shape=(n, n)
    )
    n_comp, labels = connected_components(graph, directed=False)
    return int(n_comp), labels


def detect_handles_geometric(
    points_world: npt.ArrayLike,
    fronts: Sequence[ScenePlane],
    *,
    h_d: float = 0.1,
    min_offset_m: float = 0.012,
    cluster_radius_m: float = 0.02,
    min_points: int = 12,
    min_length_m: float = 0.015,
    max_length_m: float = 0.6,
    max_width_m: float = 0.085,
    line_tolerance_m: float = 0.008,
    min_protrusion_m: float = 0.025,
    max_protrusion_m: float = 0.08,
    max_bar_width_m: float = 0.03,
    rng: np.random.Generator | None = None,
) -> list[HandleDetection]:
    """Find handles as clusters of points standing out of front planes.

    Points between ``min_offset_m`` and ``h_d`` in front of a front plane whose projection
    falls inside its polygon are clustered (Euclidean, ``cluster_radius_m``); each cluster
    gets a RANSAC line in the plane parallel to the front (``line_tolerance_m``). The
    cluster centroid, the line direction and the plane normal give the grasp pose.

    Parameters
    ----------
    points_world : (N, 3) float, metres, world frame (one frame's cloud or a fused one).
    fronts : the planes to search (usually ``SceneLayout.fronts``).
    h_d : the ADA bound on handle depth: how far in front of the plane a handle may reach, m.
    min_offset_m : points closer to the plane than this belong to the front itself, m.
    min_points : smallest accepted cluster.
    min_length_m, max_length_m, max_width_m : accepted handle sizes, metres.
    min_protrusion_m, max_protrusion_m : bounds on how far the cluster stands out of the
        front (90th percentile of its points' distances), metres. A handle's grip stands
        on posts 3-5 cm out; the lip of a counter top just above a front (1-2 cm) and
        surfaces far in front of it (a fridge's side) fall outside.
    max_bar_width_m : largest width across a bar (knobs and levers, with their rose, may be up to
        ``max_width_m``): a counter lip or a plinth edge is a wide, long strip.
    rng : generator for RANSAC (default seeded with 0).

    Returns
    -------
    Detections (``specular=False``), best score first.
    """
    pts = check_points(points_world, "points_world")
    if not 0.0 <= min_protrusion_m < max_protrusion_m:
        raise InvalidInputError(
            "0 <= min_protrusion_m < max_protrusion_m must hold "
            f"(got {min_protrusion_m}, {max_protrusion_m})"
        )
    if h_d <= min_offset_m:
        raise InvalidInputError(f"h_d must exceed min_offset_m={min_offset_m} (got {h_d})")
    gen = np.random.default_rng(0) if rng is None else rng
    prm = _GeometricParams(
        h_d,
        min_offset_m,
        cluster_radius_m,
        min_points,
        min_length_m,
        max_length_m,
        max_width_m,
        line_tolerance_m,
        min_protrusion_m,
        max_protrusion_m,
        max_bar_width_m,
    )
    out: list[HandleDetection] = []
    for front in fronts:
        dist = pts @ front.normal - front.offset
        idx = np.flatnonzero((dist > min_offset_m) & (dist < h_d))
        on_front = _FrontPoints(front, partial(_band, pts, dist, min_offset_m * 0.8))
        out += _clusters_on_front(front, pts[idx], dist[idx], on_front=on_front, prm=prm, gen=gen)
    out.sort(key=lambda h: -h.score)
    return out


def _band(pts: FloatArray, dist: FloatArray, band_m: float) -> FloatArray:
    return pts[np.abs(dist) < band_m]


def _detect_geometric_in_depth(
    depth: FloatArray,
    K: FloatArray,
    X_world_camera: Pose,
    fronts: Sequence[ScenePlane],
    *,
    h_d: float,
    rng: np.random.Generator,
    min_offset_m: float = 0.012,
) -> list[HandleDetection]:
    """:func:`detect_handles_geometric` of a depth frame's cloud, back-projecting only the
    pixels that can hold a handle of a front and the front's points near each cluster.

    The same detections as ``detect_handles_geometric(depth_to_points_world(depth, K,
    X_world_camera), fronts)`` (default sizes): a point between ``min_offset_m`` and
    ``h_d`` in front of a front, projecting inside its polygon, lies in the prism over the
    polygon, whose corners project around its pixel; the pixels are pre-selected by their
    distance to the plane from depth (a band 1 um wider), the points then tested exactly.
    """
    frame = _DepthCloud(depth, K, X_world_camera)
    prm = _GeometricParams(h_d, min_offset_m, 0.02, 12, 0.015, 0.6, 0.085, 0.008, 0.025, 0.08, 0.03)
    out: list[HandleDetection] = []
    for front in fronts:
        prism = np.vstack([front.polygon_world + lift * front.normal for lift in (0.0, h_d)])
        window = frame.window(prism)
        if window is None:
            continue
        with np.errstate(invalid="ignore"):
            approx = frame.distances(window, front)
            pre = np.flatnonzero((approx > min_offset_m - 1e-6) & (approx < h_d + 1e-6))
        pts = frame.at(window, pre)
        dist = pts @ front.normal - front.offset
        keep = (dist > min_offset_m) & (dist < h_d)
        on_front = _DepthFrontPoints(front, frame, min_offset_m * 0.8)
        out += _clusters_on_front(front, pts[keep], dist[keep], on_front=on_front, prm=prm, gen=rng)
    out.sort(key=lambda h: -h.score)
    return out


def detect_handles_specular(
    depth: npt.ArrayLike,
    rgb: npt.ArrayLike,
    K: npt.ArrayLike,
    X_world_camera: Pose,
    fronts: Sequence[ScenePlane],
    *,
    roi_margin_m: float = 0.015,
    standoff_m: float = 0.03,
    closing_px: int = 2,
    opening_px: int = 1,
    max_outside: float = 0.2,
    outside_grace_m: float = 0.04,
    handle_depth_m: float = 0.06,
    proud_m: float = 0.012,
    max_proud_ring: float = 0.2,
    min_on_plane: float = 0.1,
    min_length_m: float = 0.02,
    max_length_m: float = 0.6,
    max_width_m: float = 0.085,
    min_pixels: int = 8,
    rng: np.random.Generator | None = None,
) -> list[HandleDetection]:
    """Find shiny handles as holes (no depth) inside projected front planes.

    Two masks in the image: invalid depth and the front's projection (the ROI, shrunk by
    ``roi_margin_m`` so the front's border is ignored: pixels whose ray meets the polygon
    on the front plane or on the plane ``handle_depth_m`` in front of it, where a handle
    near the edge hides the front; at least ``min_on_plane`` of a hole must lie in the
    first). The invalid mask is closed by ``closing_px`` (to fill
    speckle), ANDed with the ROI and opened by ``opening_px`` (thin invalid lines along
    depth edges would join a hole to the invalid region beyond the front); connected
    components of handle size are kept unless their invalid region continues beyond the
    ROI by more than ``max_outside`` of their size (not counting its pixels within the
    front's polygon grown by ``outside_grace_m``: the ROI's margin, or a prior polygon a
    few cm off, may cut a handle's hole near the front's edge), or more than ``max_proud_ring`` of the
    valid pixels around them stand more than ``proud_m`` out of the front (the hole is then
    the depth shadow of something standing out, e.g. a non-shiny handle). For each, the convex hull in the plane, the ROI points on the front plane
    inside it and their centroid give the position; Canny edges of the colour image around
    the hole and a RANSAC line give the orientation.

    Parameters
    ----------
    depth : (H, W) float, metres, NaN = no return.
    rgb : (H, W, 3) uint8.
    K : (3, 3) pinhole intrinsics.
    X_world_camera : camera pose (camera frame: x right, y down, z forward).
    fronts : the planes to search.
    standoff_m : nominal distance of a handle in front of its front, metres. The hole's
        pixels are intersected with the plane shifted by it, which removes most of the
        parallax between the handle and its hole when the front is seen obliquely.
    min_length_m, max_length_m, max_width_m : accepted sizes of the hole in that plane, m.
    min_pixels : smallest accepted component.
    rng : generator for RANSAC (default seeded with 0).

    Returns
    -------
    Detections with ``specular=True`` (origin ``standoff_m`` in front of the plane), best first.
    """
    d = check_depth(depth)
    colour = check_rgb(rgb, d.shape)
    k = check_intrinsics(K)
    gen = np.random.default_rng(0) if rng is None else rng
    return _specular(
        d,
        colour,
        k,
        X_world_camera,
        fronts,
        gen=gen,
        roi_margin_m=roi_margin_m,
        standoff_m=standoff_m,
        closing_px=closing_px,
        opening_px=opening_px,
        max_outside=max_outside,
        outside_grace_m=outside_grace_m,
        handle_depth_m=handle_depth_m,
        proud_m=proud_m,
        max_proud_ring=max_proud_ring,
        min_on_plane=min_on_plane,
        min_length_m=min_length_m,
        max_length_m=max_length_m,
        max_width_m=max_width_m,
        min_pixels=min_pixels,
    )


def _specular(
    d: FloatArray,
    colour: npt.NDArray[np.uint8],
    k: FloatArray,
    X_world_camera: Pose,
    fronts: Sequence[ScenePlane],
    *,
    gen: np.random.Generator,
    roi_margin_m: float = 0.015,
    standoff_m: float = 0.03,
    closing_px: int = 2,
    opening_px: int = 1,
    max_outside: float = 0.2,
    outside_grace_m: float = 0.04,
    handle_depth_m: float = 0.06,
    proud_m: float = 0.012,
    max_proud_ring: float = 0.2,
    min_on_plane: float = 0.1,
    min_length_m: float = 0.02,
    max_length_m: float = 0.6,
    max_width_m: float = 0.085,
    min_pixels: int = 8,
) -> list[HandleDetection]:
    """:func:`detect_handles_specular` on checked inputs (depth float64 with NaN)."""
    rays_cam = pixel_rays_camera(k, d.shape)
    R = X_world_camera.rotation_matrix()
    origin = X_world_camera.position
    invalid = ~np.isfinite(d)
    holes_full = invalid
    # square structuring elements: binary closing / opening as separable min / max filters
    # (the same result, border value 0, much faster than scipy's binary morphology)
    if closing_px > 0:
        padded = np.pad(invalid, closing_px)
        closed = box_min(box_max(padded, closing_px), closing_px)
        holes_full = closed[closing_px:-closing_px, closing_px:-closing_px]
    if opening_px > 0:
        # thin lines of invalid depth (the shadow along a depth edge) must not join a
        # handle's hole to the invalid region beyond the front
        holes_full = box_max(box_min(holes_full, opening_px), opening_px)
    whole_full, _ = ndimage.label(holes_full, structure=np.ones((3, 3)))  # before any ROI
    whole_sizes = np.bincount(whole_full.ravel())
    out: list[HandleDetection] = []
    for front in fronts:
        box = _projected_bbox(front, k, X_world_camera, d.shape, lift_m=handle_depth_m)
        if box is None:
            continue
        v0, v1, u0, u1 = box
        Rp = front.X_world_plane.rotation_matrix()
        axes = Rp[:, 1:]
        # the rays' components along the normal and the plane's axes, in one product
        # (camera-frame rays times the world axes seen from the camera)
        proj = rays_cam[v0:v1, u0:u1].reshape(-1, 3) @ (R.T @ np.column_stack([front.normal, axes]))
        denom = proj[:, 0]
        ray_yz = proj[:, 1:]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (front.offset - origin @ front.normal) / denom
        facing = (denom < -1e-6) & (t > 0)
        t = np.where(facing, t, 0.0)
        base = (origin - front.X_world_plane.position) @ axes
        yz_front = base + t[:, None] * ray_yz
        roi = facing & polygon_contains(front.polygon_plane, yz_front, margin_m=roi_margin_m)
        shape = (v1 - v0, u1 - u0)
        on_plane = roi.reshape(shape)
        # a handle near the front's edge, seen obliquely, hides pixels whose rays meet the
        # front plane beyond the edge: the ROI also holds the rays that meet the polygon
        # on the plane ``handle_depth_m`` in front (the grip's face)
        rest = np.flatnonzero(facing & ~roi)
        yz_rest = base + (t[rest] + handle_depth_m / denom[rest])[:, None] * ray_yz[rest]
        roi = roi.copy()
        roi[rest] = polygon_contains(front.polygon_plane, yz_rest, margin_m=roi_margin_m)
        roi_img = roi.reshape(shape)
        grown_img: npt.NDArray[np.bool_] | None = None  # computed when first needed
        if not np.any(roi_img):
            continue
        holes = holes_full[v0:v1, u0:u1]
        whole = whole_full[v0:v1, u0:u1]
        holes = holes & roi_img
        labels, count = ndimage.label(holes, structure=np.ones((3, 3)))
        if count == 0:
            continue
        window = _RayWindow(
            t, denom, facing=facing, ray_yz=ray_yz, base=base, depth=d[v0:v1, u0:u1]
        )
        slices = ndimage.find_objects(labels)
        for lab, sl in enumerate(slices, start=1):
            if sl is None:
                continue
            comp = labels[sl] == lab
            if int(np.count_nonzero(comp)) < min_pixels:
                continue
            pad = 3
            vs = slice(max(0, sl[0].start - pad), min(shape[0], sl[0].stop + pad))
            us = slice(max(0, sl[1].start - pad), min(shape[1], sl[1].stop + pad))
            yz_pad = window.on_plane((vs, us), standoff_m)
            yz_sl = yz_pad[sl[0].start - vs.start : sl[0].stop - vs.start,
                           sl[1].start - us.start : sl[1].stop - us.start]  # fmt: skip
            comp_yz = yz_sl[comp]
            try:
                hull = ConvexHull(comp_yz)
            except (QhullError, ValueError):
                continue
            poly = comp_yz[hull.vertices]
            sub_roi = roi_img[sl]
            sub_yz = yz_sl[sub_roi]
            on_hull = sub_yz[polygon_contains(poly, sub_yz, margin_m=-1e-4)]
            if len(on_hull) < 3:
                continue
            centre_yz = on_hull.mean(axis=0)
            # orientation from colour edges around the hole (the hole's own outline is
            # only as sharp as the depth sensor; the RGB edge is the handle's silhouette)
            near = ndimage.binary_dilation(labels[vs, us] == lab, iterations=2)
            # the luma of the hole's window only (the same values as of the whole image)
            crop = colour[v0:v1, u0:u1][vs, us]
            edges = canny(to_gray(crop), mask=near)
            edge_yz = yz_pad[edges & roi_img[vs, us]]
            pts_2d = edge_yz if len(edge_yz) >= 6 else on_hull
            direction, length, width, kind, _ = _line_frame(pts_2d, 0.006, gen, 0.06)
            # size from the hull (edges may lie on the handle's outline only); the hull's own
            # main axis when it is the narrower fit (a long hole's edges may tilt the line)
            rel = on_hull - centre_yz
            _, _, vt = np.linalg.svd(rel, full_matrices=False)
            if kind != "knob" and np.ptp(rel @ vt[1]) < np.ptp(
                rel @ np.array([-direction[1], direction[0]])
            ):
                direction = vt[0]
            along = rel @ direction
            across = rel @ np.array([-direction[1], direction[0]])
            length = float(np.ptp(along))
            w_lo, w_hi = np.percentile(across, [5, 95])  # posts widen a hole at its ends
            width = float(w_hi - w_lo)
            if kind == "knob" or length < width:
                kind = classify_handle_kind(along, across)
            if not (min_length_m <= length <= max_length_m and width <= max_width_m):
                continue
            if np.count_nonzero(on_plane[sl] & comp) < min_on_plane * np.count_nonzero(comp):
                continue  # wholly beyond the front's edge (its shadow), not in front of it
            proud, valid = window.proud((vs, us), proud_m)
            ring = ndimage.binary_dilation(labels[vs, us] == lab, iterations=2)
            ring &= valid
            n_ring = int(np.count_nonzero(ring))
            if n_ring and np.count_nonzero(ring & proud) > max_proud_ring * n_ring:
                continue
            # a hole cut by the ROI's outline that continues well beyond it is no handle (the
            # invalid region around the front); one that only grazes it is (a handle near
            # the front's edge, seen obliquely)
            n_in = int(np.count_nonzero(comp))
            outer = np.unique(whole[sl][comp])
            outer = outer[outer > 0]
            n_whole = int(whole_sizes[outer].sum())
            if n_whole - n_in > max_outside * n_in and outside_grace_m > 0:
                # the front as far as it may reach (its polygon grown by outside_grace_m, on
                # either plane): a hole continuing only this far beyond the ROI is cut by the
                # ROI's margin or by a polygon a few cm off (a prior front), it is not part
                # of the invalid region around the front
                if grown_img is None:
                    everything = (slice(None), slice(None))
                    yz_f = window.on_plane(everything, handle_depth_m).reshape(-1, 2)
                    grown = facing & (
                        polygon_contains(front.polygon_plane, yz_front, margin_m=-outside_grace_m)
                        | polygon_contains(front.polygon_plane, yz_f, margin_m=-outside_grace_m)
                    )
                    grown_img = grown.reshape(shape) | roi_img
                n_near = int(np.count_nonzero(np.isin(whole, outer) & grown_img & ~holes))
                n_whole -= n_near
            if n_whole - n_in > max_outside * n_in or vs.start == 0 or us.start == 0:
                continue
            if vs.stop == shape[0] or us.stop == shape[1]:
                continue
            points_plane = np.column_stack([np.full(len(on_hull), standoff_m), on_hull])
            points_w = front.from_plane(points_plane)
            centre_w = front.from_plane(np.array([[standoff_m, *centre_yz]]))[0]
            pose = _handle_pose(front, centre_w, direction)
            score = min(1.0, len(on_hull) / 60.0)
            out.append(HandleDetection(pose, kind, length, width, True, score, points_w, front))
    out.sort(key=lambda h: -h.score)
    return out


class _RayWindow:
    """The rays of one front's pixel window (a crop of the image) against that front.

    ``t``, ``denom``, ``facing`` (N,) and ``ray_yz`` (N, 2) are flat over the window (row
    major); ``base`` (2,) is the camera centre in the plane's (y, z); ``depth`` the
    window's (h, w) depth image.
    """

    def __init__(
        self,
        t: FloatArray,
        denom: FloatArray,
        *,
        facing: npt.NDArray[np.bool_],
        ray_yz: FloatArray,
        base: FloatArray,
        depth: FloatArray,
    ) -> None:
        shape = depth.shape
        self.t, self.denom = t.reshape(shape), denom.reshape(shape)
        self.facing, self.ray_yz = facing.reshape(shape), ray_yz.reshape(*shape, 2)
        self.base, self.depth = base, depth

    def on_plane(self, sl: tuple[slice, slice], lift_m: float) -> FloatArray:
        """(h, w, 2): where the rays of a sub-window meet the plane ``lift_m`` in front of
        the front, in its (y, z); ``base`` for rays that do not face it."""
        f = self.facing[sl]
        t = np.where(f, self.t[sl] + lift_m / np.where(f, self.denom[sl], -1.0), 0.0)
        return np.asarray(self.base + t[..., None] * self.ray_yz[sl])

    def proud(
        self, sl: tuple[slice, slice], proud_m: float
    ) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """(h, w) pixels of a sub-window standing more than ``proud_m`` (and less than
        15 cm) out of the front, and (h, w) those with depth on a facing ray."""
        with np.errstate(invalid="ignore"):
            t = np.where(self.facing[sl], self.t[sl], np.nan)
            sd = (self.depth[sl] - t) * self.denom[sl]
            return (sd > proud_m) & (sd < 0.15), np.isfinite(sd)


def _projected_bbox(
    front: ScenePlane,
    K: FloatArray,
    X_world_camera: Pose,
    shape: tuple[int, int],
    *,
    lift_m: float = 0.0,
) -> tuple[int, int, int, int] | None:
    """Pixel box (v0, v1, u0, u1) covering the front's polygon, or None if not in view.

    ``lift_m`` > 0: the box also covers the polygon moved that far out of the front (what
    stands in front of it, e.g. a handle).
    """
    corners = front.polygon_world
    if lift_m > 0.0:
        corners = np.vstack([corners, corners + lift_m * front.normal])
    corners_cam = transform(X_world_camera.inverse(), corners)
    z = corners_cam[:, 2]
    h, w = shape
    if np.all(z <= 0.05):
        return None
    if np.any(z <= 0.05):  # straddles the image plane: search the whole image
        return 0, h, 0, w
    u = K[0, 0] * corners_cam[:, 0] / z + K[0, 2]
    v = K[1, 1] * corners_cam[:, 1] / z + K[1, 2]
    u0, u1 = max(0, int(np.floor(u.min()))), min(w, int(np.ceil(u.max())) + 1)
    v0, v1 = max(0, int(np.floor(v.min()))), min(h, int(np.ceil(v.max())) + 1)
    if u0 >= u1 or v0 >= v1:
        return None
    return v0, v1, u0, u1


def detect_handles(
    depth: npt.ArrayLike,
    rgb: npt.ArrayLike,
    K: npt.ArrayLike,
    X_world_camera: Pose,
    fronts: Sequence[ScenePlane],
    *,
    h_d: float = 0.1,
    merge_radius_m: float = 0.05,
    rng: np.random.Generator | None = None,
) -> list[HandleDetection]:
    """Run both detectors on one RGB-D frame and merge them.

    A specular detection within ``merge_radius_m`` (in the front plane) of a geometric one
    is the geometric handle's own depth shadow and is dropped: the geometric one has depth.

    Parameters
    ----------
    depth, rgb, K, X_world_camera : one RGB-D frame (see :func:`detect_handles_specular`).
    fronts : planes to search.  h_d : ADA handle depth bound, metres.

    Returns
    -------
    Detections, best score first.
    """
    gen = np.random.default_rng(0) if rng is None else rng
    if h_d <= 0.012:
        raise InvalidInputError(f"h_d must exceed min_offset_m=0.012 (got {h_d})")
    # the same detections as detect_handles_geometric(depth_to_points_world(...)), with
    # only the pixels near each front back-projected
    d, k = check_depth(depth), check_intrinsics(K)
    colour = check_rgb(rgb, d.shape)
    geometric = _detect_geometric_in_depth(d, k, X_world_camera, fronts, h_d=h_d, rng=gen)
    specular = _specular(d, colour, k, X_world_camera, fronts, gen=gen)
    merged = list(geometric)
    for s in specular:
        duplicates = [
            g
            for g in geometric
            if np.linalg.norm(
                s.front.to_plane(g.position[None])[0, 1:]
                - s.front.to_plane(s.position[None])[0, 1:]
            )
            < merge_radius_m
        ]
        if not duplicates:
            merged.append(s)
    merged.sort(key=lambda h: -h.score)
    return merged


def closest_to(
    detections: Sequence[HandleDetection],
    X_world_stored: Pose,
    *,
    max_distance_m: float = 0.15,
) -> HandleDetection:
    """The detection nearest to a stored (remembered) handle pose: verification of the map.

    Raises
    ------
    NotFoundError
        If no detection lies within ``max_distance_m`` of the stored position.
    """
    if not detections:
        raise NotFoundError("no handle detected to verify the stored handle against")
    dist = [float(np.linalg.norm(h.position - X_world_stored.position)) for h in detections]
    best = int(np.argmin(dist))
    if dist[best] > max_distance_m:
        raise NotFoundError(
            f"no detected handle within {max_distance_m} m of the stored one "
            f"(nearest at {dist[best]:.3f} m)"
        )
    return detections[best]
