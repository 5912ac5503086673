"""Door candidates from one RGB-D frame (Manhattan hypothesis), door features and recall."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import cast

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from articulation import FloatArray, Pose, readonly
from articulation.errors import InvalidInputError, NotFoundError
from mapping._cloud import pixel_rays_camera, transform
from mapping._image import BoolArray, canny, runs_1d, to_gray
from mapping._planes import FrontPlane, ScenePlane, plane_frame
from mapping._validate import check_depth, check_intrinsics, check_rgb

#: Constants of the seed's door similarity (Nagahama et al.).
SIMILARITY_C1 = 0.1
SIMILARITY_C2 = 0.5
#: Default recall threshold: the similarity of identical features is C2**2 = 0.25; 0.2
#: accepts a combined feature error of about 2.5 cm in each of the two factors.
RECALL_THRESHOLD = 0.2
#: The sides of a door candidate, as seen from the front.
SIDES = ("left", "right", "bottom", "top")


def _sides(sides: object) -> frozenset[str]:
    if isinstance(sides, str) or not isinstance(sides, (set, frozenset, tuple, list)):
        raise InvalidInputError(f"hidden_sides must be a set of side names (got {sides!r})")
    unknown = {str(x) for x in sides} - set(SIDES)
    if unknown:
        raise InvalidInputError(f"hidden_sides must be among {list(SIDES)} (got {sorted(unknown)})")
    return frozenset(str(x) for x in sides)


@dataclass(frozen=True, slots=True, eq=False)
class DoorCandidate:
    """A closed quadrangle (rectangle in its plane) that may be a door or drawer front.

    Attributes
    ----------
    X_world_door : pose of the rectangle's centre, world frame: x = the plane's normal
        (towards the camera), z = up, y = z x x (to the right as seen from the front).
    width_m, height_m : rectangle size, metres (along y and z).
    corners_world : (4, 3) float64, metres: bottom-left, bottom-right, top-right, top-left
        as seen from the front.
    corners_px : (4, 2) float64, (u, v) pixels of the same corners in the source image.
    score : in [0, 1], mean edge support of the four sides.
    plane : the rectangle as a plane patch (kind "front"), e.g. for
        :func:`pixel_to_point`'s fallback.
    hidden_sides : the sides (of ``SIDES``: "left", "right", "bottom", "top", as seen from
        the front) that may not be the door's own edges: just beyond them the camera sees
        no return, something in front of the plane (e.g. the robot's own torso) or the
        image border, so the door may go on there. Empty when all four are seen.
    """

    X_world_door: Pose
    width_m: float
    height_m: float
    corners_world: FloatArray = field(repr=False)
    corners_px: FloatArray = field(repr=False)
    score: float
    plane: FrontPlane = field(repr=False)
    hidden_sides: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "corners_world", readonly(self.corners_world, (4, 3), name="corners_world")
        )
        object.__setattr__(self, "corners_px", readonly(self.corners_px, (4, 2), name="corners_px"))
        object.__setattr__(self, "hidden_sides", _sides(self.hidden_sides))

    def contains(self, point_world: npt.ArrayLike, *, margin_m: float = 0.0) -> bool:
        """True if the point's projection on the door plane lies inside the rectangle.

        ``margin_m`` > 0 grows the rectangle by that distance.
        """
        p = readonly(point_world, (3,), name="point_world")
        local = self.X_world_door.inverse().transform_points(p[None])[0]
        return bool(
            abs(local[1]) <= self.width_m / 2 + margin_m
            and abs(local[2]) <= self.height_m / 2 + margin_m
        )


@dataclass(frozen=True, slots=True, eq=False)
class DoorFeatures:
    """The seed's pose-invariant door features, metres.

    Attributes
    ----------
    door_height : D_H.  door_width : D_W.  centre_height : D_Z, of the centre above the floor.
    handle_offset_y, handle_offset_z : (H_Y, H_Z), the handle relative to the door centre
        along the door frame's y (right as seen from the front) and z (up).
    hidden_sides : the sides (of ``SIDES``) that were not seen (``DoorCandidate.hidden_sides``):
        there the door may go on beyond its features' extent.
    """

    door_height: float
    door_width: float
    centre_height: float
    handle_offset_y: float
    handle_offset_z: float
    hidden_sides: frozenset[str] = frozenset()

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden_sides", _sides(self.hidden_sides))
        for name in (
            "door_height",
            "door_width",
            "centre_height",
            "handle_offset_y",
            "handle_offset_z",
        ):
            value = float(getattr(self, name))
            if not np.isfinite(value):
                raise InvalidInputError(f"{name} must be finite (got {value})")
            object.__setattr__(self, name, value)
        if self.door_height <= 0 or self.door_width <= 0:
            raise InvalidInputError(
                "door_height and door_width must be > 0 "
                f"(got {self.door_height}, {self.door_width})"
            )

    def shape_vector(self) -> FloatArray:
        """(3,) [D_H, D_W, D_Z], metres."""
        return np.array([self.door_height, self.door_width, self.centre_height])

    def handle_vector(self) -> FloatArray:
        """(2,) [H_Y, H_Z], metres."""
        return np.array([self.handle_offset_y, self.handle_offset_z])


@dataclass(frozen=True, slots=True, eq=False)
class DoorRecall:
    """Result of :func:`recall`: which stored door, through which candidate, how similar."""

    door_id: str
    candidate: DoorCandidate
    features: DoorFeatures
    similarity: float


def door_features(
    candidate: DoorCandidate, handle_point_world: npt.ArrayLike, *, floor_height_m: float = 0.0
) -> DoorFeatures:
    """Door features of a candidate with a handle point (e.g. a clicked pixel's 3D point).

    Parameters
    ----------
    candidate : the door's rectangle.
    handle_point_world : (3,) metres, world frame.
    floor_height_m : height of the floor in the world frame, metres.
    """
    p = readonly(handle_point_world, (3,), name="handle_point_world")
    local = candidate.X_world_door.inverse().transform_points(p[None])[0]
    return DoorFeatures(
        door_height=candidate.height_m,
        door_width=candidate.width_m,
        centre_height=float(candidate.X_world_door.position[2] - floor_height_m),
        handle_offset_y=float(local[1]),
        handle_offset_z=float(local[2]),
        hidden_sides=candidate.hidden_sides,
    )


def completed_features(
    seen: DoorFeatures, stored: DoorFeatures
) -> tuple[DoorFeatures, DoorFeatures]:
    """Two doors' features made comparable where one of them was partly hidden.

    Edges are taken relative to the handle (the click). A hidden side's edge is where the
    door was last seen; the door may go on beyond it. So where one door's side is hidden
    and the other's edge lies beyond it, the hidden one is taken to reach there; where
    both are hidden, both reach the farther one. A side seen in both views, and a hidden
    edge that the other door does not reach, still count in the seed's similarity.

    Parameters
    ----------
    seen : features from the current view (:func:`door_features`).
    stored : a taught door's features.

    Returns
    -------
    (seen, stored) completed; the inputs themselves where nothing is hidden.
    """
    if not seen.hidden_sides and not stored.hidden_sides:
        return seen, stored

    def edges(f: DoorFeatures) -> dict[str, float]:
        """Edge positions relative to the handle, door frame (y right, z up), metres."""
        return {
            "left": -f.door_width / 2 - f.handle_offset_y,
            "right": f.door_width / 2 - f.handle_offset_y,
            "bottom": -f.door_height / 2 - f.handle_offset_z,
            "top": f.door_height / 2 - f.handle_offset_z,
        }

    def rebuilt(f: DoorFeatures, e: dict[str, float]) -> DoorFeatures:
        handle_height = f.centre_height + f.handle_offset_z
        return DoorFeatures(
            door_height=e["top"] - e["bottom"],
            door_width=e["right"] - e["left"],
            centre_height=handle_height + (e["top"] + e["bottom"]) / 2,
            handle_offset_y=-(e["left"] + e["right"]) / 2,
            handle_offset_z=-(e["top"] + e["bottom"]) / 2,
            hidden_sides=f.hidden_sides,
        )

    a, b = edges(seen), edges(stored)
    for side in SIDES:
        far = min if side in ("left", "bottom") else max
        beyond = far(a[side], b[side])
        if side in seen.hidden_sides:
            a[side] = beyond
        if side in stored.hidden_sides:
            b[side] = beyond
    return rebuilt(seen, a), rebuilt(stored, b)


def door_similarity(a: DoorFeatures, b: DoorFeatures) -> float:
    """The seed's similarity of two doors, in [C1**2, C2**2] = [0.01, 0.25].

    ``max(C1, C2 - |[D_H, D_W, D_Z]_a - [D_H, D_W, D_Z]_b|) *
    max(C1, C2 - |[H_Y, H_Z]_a - [H_Y, H_Z]_b|)`` with Euclidean norms, C1 = 0.1, C2 = 0.5.
    """
    shape = float(np.linalg.norm(a.shape_vector() - b.shape_vector()))
    handle = float(np.linalg.norm(a.handle_vector() - b.handle_vector()))
    return max(SIMILARITY_C1, SIMILARITY_C2 - shape) * max(SIMILARITY_C1, SIMILARITY_C2 - handle)


def recall(
    candidates: Sequence[DoorCandidate],
    clicked_handle_point_world: npt.ArrayLike,
    stored_doors: Mapping[str, DoorFeatures],
    *,
    threshold: float = RECALL_THRESHOLD,
    floor_height_m: float = 0.0,
    max_plane_distance_m: float = 0.12,
    margin_m: float = 0.03,
) -> DoorRecall:
    """Recall a taught door from the current candidates and a clicked handle point.

    Every candidate whose rectangle (grown by ``margin_m``) contains the click's projection
    and whose plane is within ``max_plane_distance_m`` of it is paired with every stored
    door; the pair (i, j) of highest :func:`door_similarity` wins if it reaches
    ``threshold``. Hidden sides (``DoorCandidate.hidden_sides``, e.g. a base cabinet door's
    bottom behind the robot's own torso, in this view or when the door was taught) reach
    as far as the other door's edge (:func:`completed_features`), so only what the camera
    saw counts. The features are pose-invariant, so the furniture may have moved or
    turned about the vertical and the robot may look from elsewhere.

    Parameters
    ----------
    candidates : from :func:`detect_door_candidates` on the current frame.
    clicked_handle_point_world : (3,) metres, world frame (see :func:`pixel_to_point`).
    stored_doors : door id (e.g. the map IRI) -> its taught features.
    threshold : the least similarity accepted.

    Raises
    ------
    NotFoundError
        If no candidate contains the click, or the best similarity is below ``threshold``.
    """
    p = readonly(clicked_handle_point_world, (3,), name="clicked_handle_point_world")
    if not stored_doors:
        raise NotFoundError("no stored doors to recall from")
    around = [
        c
        for c in candidates
        if c.contains(p, margin_m=margin_m)
        and abs(float(c.plane.signed_distance(p[None])[0])) <= max_plane_distance_m
    ]
    if not around:
        raise NotFoundError(
            f"none of the {len(candidates)} door candidates contains the clicked point "
            f"{np.round(p, 3).tolist()}"
        )
    best: DoorRecall | None = None
    for c in around:
        feats = door_features(c, p, floor_height_m=floor_height_m)
        for door_id, stored in stored_doors.items():
            seen, ref = completed_features(feats, stored)
            s = door_similarity(seen, ref)
            if best is None or s > best.similarity:
                best = DoorRecall(door_id, c, seen, s)
    assert best is not None
    if best.similarity < threshold:
        raise NotFoundError(
            f"no stored door is similar enough: best {best.door_id!r} with similarity "
            f"{best.similarity:.3f} < threshold {threshold}"
        )
    return best


def pixel_to_point(  # noqa: PLR0917 - the positional order mirrors the camera model
    u: float,
    v: float,
    depth: npt.ArrayLike,
    K: npt.ArrayLike,
    X_world_camera: Pose,
    fallback_plane: ScenePlane | None = None,
) -> FloatArray:
    """3D world point of an image pixel (a click).

    The pixel's depth is used where it has a return; a pixel without depth (a shiny
    handle) is intersected with ``fallback_plane`` (e.g. the front or door plane behind it).

    Parameters
    ----------
    u, v : pixel column and row (sub-pixel allowed).
    depth : (H, W) metres, NaN = no return.  K : (3, 3).  X_world_camera : camera pose.
    fallback_plane : plane used when the pixel has no depth.

    Returns
    -------
    (3,) float64, metres, world frame.

    Raises
    ------
    InvalidInputError
        If (u, v) lies outside the image.
    NotFoundError
        If the pixel has no depth and no fallback plane is given (or the ray misses it).
    """
    d = check_depth(depth)
    k = check_intrinsics(K)
    h, w = d.shape
    if not (0 <= u <= w - 1 and 0 <= v <= h - 1):
        raise InvalidInputError(f"pixel (u={u}, v={v}) must lie inside the {w} x {h} image")
    ray_cam = np.array([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], 1.0])
    z = d[round(v), round(u)]
    if np.isfinite(z):
        point: FloatArray = X_world_camera.transform_points((ray_cam * z)[None])[0]
        return point
    if fallback_plane is None:
        raise NotFoundError(f"pixel (u={u}, v={v}) has no depth and no fallback plane was given")
    ray = X_world_camera.rotation_matrix() @ ray_cam
    o = X_world_camera.position
    denom = float(ray @ fallback_plane.normal)
    if abs(denom) < 1e-9:
        raise NotFoundError("the pixel's ray is parallel to the fallback plane")
    t = (fallback_plane.offset - float(o @ fallback_plane.normal)) / denom
    if t <= 0:
        raise NotFoundError("the fallback plane lies behind the camera for this pixel")
    return np.asarray(o + t * ray, dtype=np.float64)


# --------------------------------------------------------------------------------------
# door candidates


def bilateral_filter_depth(
    depth: FloatArray, *, radius_px: int = 2, sigma_px: float = 1.5, sigma_rel: float = 0.01
) -> FloatArray:
    """Edge-preserving smoothing of a depth image (NaN = no return stays NaN).

    Parameters
    ----------
    depth : (H, W) float64 metres.
    radius_px, sigma_px : window half-size and spatial sigma, pixels.
    sigma_rel : range sigma as a fraction of the centre depth (noise grows with depth).
    """
    d = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(d)
    filled = np.where(valid, d, 0.0)
    pad = radius_px
    dp = np.pad(filled, pad)
    vp = np.pad(valid, pad)
    h, w = d.shape
    num = np.zeros_like(d)
    den = np.zeros_like(d)
    sr2 = 2.0 * (sigma_rel * np.where(valid, d, 1.0)) ** 2
    for dv in range(-radius_px, radius_px + 1):
        for du in range(-radius_px, radius_px + 1):
            ws = np.exp(-(dv * dv + du * du) / (2.0 * sigma_px**2))
            sh = dp[pad + dv : pad + dv + h, pad + du : pad + du + w]
            sv = vp[pad + dv : pad + dv + h, pad + du : pad + du + w]
            wgt = ws * np.exp(-((sh - filled) ** 2) / sr2) * sv
            num += wgt * sh
            den += wgt
    out = np.full_like(d, np.nan)
    out[valid] = num[valid] / den[valid]
    return out


def _pixel_normals(points: FloatArray, step: int, window: int) -> FloatArray:
    """Per-pixel normals (H, W, 3) of an organised cloud, facing the camera.

    Central differences over ``step`` pixels, averaged over a ``window`` x ``window`` box
    (ignoring pixels without depth) before the cross product: integral-image style normals.
    """
    du = np.full_like(points, np.nan)
    dv = np.full_like(points, np.nan)
    du[:, step:-step] = points[:, 2 * step :] - points[:, : -2 * step]
    dv[step:-step] = points[2 * step :] - points[: -2 * step]

    def box_mean(a: FloatArray) -> FloatArray:
        ok = np.all(np.isfinite(a), axis=-1)
        filled = np.where(ok[..., None], a, 0.0)
        s = ndimage.uniform_filter(filled, size=(window, window, 1), mode="constant")
        c = ndimage.uniform_filter(ok.astype(np.float64), size=window, mode="constant")
        with np.errstate(invalid="ignore", divide="ignore"):
            m = s / c[..., None]
        m[c < 0.5] = np.nan
        return np.asarray(m, dtype=np.float64)

    n = np.cross(box_mean(du), box_mean(dv))
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / norm
    flip = np.einsum("...i,...i->...", n, points) > 0
    n[flip] *= -1
    return np.asarray(n, dtype=np.float64)


def _peaks(
    values: FloatArray, *, bin_width: float, min_count: int, suppress: float, circular: bool
) -> list[float]:
    """Modes of a 1-D sample (histogram peaks, greedy with suppression), best first."""
    values = values[np.isfinite(values)]  # a finite normal can sit on a pixel with no point
    if len(values) == 0:
        return []
    if circular:
        lo, hi = -np.pi, np.pi
    else:
        lo, hi = float(values.min()) - bin_width, float(values.max()) + bin_width
    nbins = max(1, int(np.ceil((hi - lo) / bin_width)))
    hist, edges = np.histogram(values, bins=nbins, range=(lo, hi))
    centres = (edges[:-1] + edges[1:]) / 2
    hist = hist.astype(np.float64)
    k = np.array([1.0, 2.0, 1.0])
    smooth = (
        ndimage.convolve1d(hist, k, mode="wrap" if circular else "constant")
        if len(hist) > 2
        else hist * 4
    )
    peaks: list[float] = []
    work = smooth.copy()
    while True:
        i = int(np.argmax(work))
        if work[i] < min_count:
            break
        centre = float(centres[i])
        sel = np.abs(_wrap(values - centre) if circular else values - centre) < bin_width * 1.5
        if np.count_nonzero(sel) >= min_count:
            peaks.append(float(np.mean(values[sel])) if not circular else _circ_mean(values[sel]))
        dist = np.abs(_wrap(centres - centre) if circular else centres - centre)
        work[dist < suppress] = 0
        if not np.any(work > 0):
            break
    return peaks


def _wrap(a: FloatArray) -> FloatArray:
    return np.asarray((a + np.pi) % (2 * np.pi) - np.pi, dtype=np.float64)


def _circ_mean(a: FloatArray) -> float:
    return float(np.arctan2(np.sin(a).mean(), np.cos(a).mean()))


@dataclass(frozen=True, slots=True)
class _PlaneImage:
    normal: FloatArray
    offset: float
    X_world_plane: Pose
    y0: float
    z0: float
    res: float
    gray: FloatArray
    mask: BoolArray


def detect_door_candidates(
    depth: npt.ArrayLike,
    rgb: npt.ArrayLike,
    K: npt.ArrayLike,
    X_world_camera: Pose,
    *,
    resolution_m: float | None = None,
    min_plane_pixels: int = 1500,
    min_size_m: float = 0.12,
    max_width_m: float = 1.4,
    max_height_m: float = 2.4,
    min_coverage: float = 0.75,
    max_candidates: int = 40,
    stride: int = 2,
    oblique_leaves: bool = True,
    min_leaf_angle_deg: float = 10.0,
) -> list[DoorCandidate]:
    """Door (and drawer) candidates from one RGB-D frame under the Manhattan hypothesis.

    Steps: bilateral filtering of depth; per-pixel normals; clustering of the normals of
    vertical surfaces by azimuth and of their points by offset -> planes perpendicular to
    the floor; per plane, a fronto-parallel 2-D image of the plane (``resolution_m`` per
    cell, sampled from the colour image); Canny edges on it (colour, because depth edges are
    noisy); Hough lines restricted to the two Manhattan directions (parallel and
    perpendicular to the floor: one accumulator per row and per column of the plane image,
    bridging small gaps, like the probabilistic Hough transform's segments); closed
    quadrangles whose four sides are covered by edges (``min_coverage`` on average) and that
    no inner line splits -> candidates. Candidates that are not doors are allowed.

    Parameters
    ----------
    depth : (H, W) metres, NaN = no return.  rgb : (H, W, 3) uint8.  K : (3, 3).
    X_world_camera : camera pose; world z must be up (the floor's normal).
    resolution_m : cell size of the plane images, metres; default about one image pixel at
        the plane's median distance (so the thin gaps between fronts stay visible).
    min_plane_pixels : smallest plane, in full-resolution image pixels.
    min_size_m, max_width_m, max_height_m : accepted rectangle sizes, metres.
    min_coverage : least mean fraction of the four sides supported by edges (each side
        needs at least 0.5); also the fraction above which an inner line splits a rectangle.
    max_candidates : keep this many best candidates.
    stride : planes are segmented on every ``stride``-th depth pixel (rows and columns);
        the plane images and edges use the full-resolution colour image.
    oblique_leaves : also search vertical planes at more than ``min_leaf_angle_deg`` to
        the room's axes (the largest plane in view and its perpendicular): an opened
        door leaf. Such a plane's connected depth regions (1 cm cells, holes closed) that
        fill at least 75 % of their bounding rectangle become candidates (score = the
        fill), since an open leaf's sides rarely all show colour edges. Where the leaf
        is hidden (e.g. its bottom by the robot's own body) the rectangle is the visible
        part.

    Returns
    -------
    Candidates, best score first.
    """
    d_full = check_depth(depth)
    colour = check_rgb(rgb, d_full.shape)
    k_full = check_intrinsics(K)
    if stride < 1:
        raise InvalidInputError(f"stride must be >= 1 (got {stride})")
    # planes are found on a decimated depth image (normals are smooth anyway); edges and
    # plane images use the full-resolution colour image
    d = d_full[::stride, ::stride]
    k = k_full.copy()
    k[:2] /= stride
    min_px = max(1, min_plane_pixels // stride**2)
    smooth = bilateral_filter_depth(d)
    rays = pixel_rays_camera(k, d.shape)
    points_cam = rays * smooth[..., None]
    # differences over about 5 and averages over about 10 full-resolution pixels
    normals_cam = _pixel_normals(
        points_cam, step=max(1, round(5 / stride)), window=max(3, (10 // stride) | 1)
    )
    R = X_world_camera.rotation_matrix()
    normals = normals_cam @ R.T
    points = points_cam @ R.T + X_world_camera.position
    gray = to_gray(colour)
    ok = np.all(np.isfinite(normals), axis=-1)
    vertical = ok & (np.abs(np.where(ok, normals[..., 2], 1.0)) < 0.15)
    az = np.arctan2(normals[..., 1], normals[..., 0])
    planes: list[tuple[FloatArray, float, BoolArray]] = []
    for a in _peaks(
        az[vertical],
        bin_width=np.deg2rad(2.0),
        min_count=min_px,
        suppress=np.deg2rad(12.0),
        circular=True,
    ):
        n = np.array([np.cos(a), np.sin(a), 0.0])
        member_dir = vertical & (np.abs(_wrap(np.where(vertical, az, 0.0) - a)) < np.deg2rad(8))
        s = points[member_dir] @ n
        for off in _peaks(s, bin_width=0.01, min_count=min_px, suppress=0.04, circular=False):
            tol = 0.015 + 0.003 * np.where(ok, smooth, 0.0) ** 2
            members = member_dir & (np.abs(np.where(ok, points @ n, np.inf) - off) < tol)
            if np.count_nonzero(members) < min_px:
                continue
            # refine: least-squares plane of the members, kept perpendicular to the floor
            p = points[members]
            c = p.mean(axis=0)
            _, _, vt = np.linalg.svd((p - c)[:, :2], full_matrices=False)
            n_fit = np.array([vt[1, 0], vt[1, 1], 0.0])
            n_fit = n_fit if n_fit @ n > 0 else -n_fit
            off_fit = float(n_fit @ c)
            members = member_dir & (np.abs(np.where(ok, points @ n_fit, np.inf) - off_fit) < tol)
            planes.append((n_fit, off_fit, members))
    out: list[DoorCandidate] = []
    for n, off, members in planes:
        res = resolution_m
        if res is None:
            res = float(np.clip(np.median(smooth[members]) / k_full[0, 0], 0.002, 0.008))
        members_full = np.repeat(np.repeat(members, stride, axis=0), stride, axis=1)
        members_full = members_full[: d_full.shape[0], : d_full.shape[1]]
        img = _plane_image(
            n,
            off,
            points[members],
            members_full,
            gray,
            K=k_full,
            X_world_camera=X_world_camera,
            res=res,
        )
        if img is None:
            continue
        out.extend(
            _rectangles(
                img,
                k_full,
                X_world_camera,
                min_size_m=min_size_m,
                max_width_m=max_width_m,
                max_height_m=max_height_m,
                min_coverage=min_coverage,
            )
        )
    if oblique_leaves and planes:
        # Manhattan hypothesis relaxed: a vertical plane at an angle to the room's axes
        # (those of the largest plane in view) is an opened leaf; its extent comes from
        # its depth region, since an open leaf's sides rarely all show colour edges
        dominant = max(planes, key=lambda t: int(np.count_nonzero(t[2])))[0]
        for n, off, members in planes:
            ang = float(np.arccos(np.clip(abs(float(n @ dominant)), 0.0, 1.0)))
            if min(ang, np.pi / 2 - ang) < np.deg2rad(min_leaf_angle_deg):
                continue
            out.extend(
                _leaf_candidates(
                    n,
                    off,
                    points[members],
                    k_full,
                    X_world_camera,
                    min_size_m=min_size_m,
                    max_width_m=max_width_m,
                    max_height_m=max_height_m,
                )
            )
    out.sort(key=lambda c: -c.score)
    return [
        replace(c, hidden_sides=_hidden_sides(c, d_full, k_full, X_world_camera))
        for c in _dedupe(out)[:max_candidates]
    ]


def _hidden_sides(
    c: DoorCandidate,
    depth: FloatArray,
    K: FloatArray,
    X_world_camera: Pose,
    *,
    beyond_m: float = 0.03,
    in_front_m: float = 0.1,
    min_fraction: float = 0.5,
) -> frozenset[str]:
    """The sides of a candidate beyond which the camera does not see the door's plane.

    Points ``beyond_m`` outside each side (along its middle 80 %) are projected into the
    image; a point is unseen if it falls outside the image, has no return, or shows
    something more than ``in_front_m`` in front of the plane (an occluder, e.g. the
    robot's own torso). A side is hidden if at least ``min_fraction`` of its points are.
    """
    R = c.X_world_door.rotation_matrix()
    bl, br, tr, tl = c.corners_world
    ends = {"left": (bl, tl, -R[:, 1]), "right": (br, tr, R[:, 1])}
    ends |= {"bottom": (bl, br, -R[:, 2]), "top": (tl, tr, R[:, 2])}
    t = np.linspace(0.1, 0.9, 17)[:, None]
    h, w = depth.shape
    hidden = set()
    for side, (a, b, out) in ends.items():
        pts = a + t * (b - a) + beyond_m * out
        cam = transform(X_world_camera.inverse(), pts)
        z = cam[:, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.round(K[0, 0] * cam[:, 0] / z + K[0, 2])
            v = np.round(K[1, 1] * cam[:, 1] / z + K[1, 2])
        inside = (z > 0.05) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
        d = np.full(len(pts), np.nan)
        d[inside] = depth[v[inside].astype(np.int64), u[inside].astype(np.int64)]
        with np.errstate(invalid="ignore"):
            unseen = ~inside | ~np.isfinite(d) | (d < z - in_front_m)
        if float(np.mean(unseen)) >= min_fraction:
            hidden.add(side)
    return frozenset(hidden)


def _leaf_candidates(
    n: FloatArray,
    off: float,
    member_points: FloatArray,
    K: FloatArray,
    X_world_camera: Pose,
    *,
    min_size_m: float,
    max_width_m: float,
    max_height_m: float,
    cell_m: float = 0.01,
    min_fill: float = 0.6,
) -> list[DoorCandidate]:
    """Rectangles of the plane's connected depth regions that fill their bounding box."""
    if len(member_points) < 10:
        return []
    X = plane_frame(n, n * off)
    R = X.rotation_matrix()
    yz = (member_points - X.position) @ R[:, 1:]
    lo, hi = yz.min(axis=0), yz.max(axis=0)
    size = np.floor((hi - lo) / cell_m).astype(np.int64) + 1
    if np.prod(size) > 4_000_000:
        return []
    grid = np.zeros((int(size[1]), int(size[0])), dtype=bool)  # rows: z downwards
    cols = np.floor((yz[:, 0] - lo[0]) / cell_m).astype(np.int64)
    rows = int(size[1]) - 1 - np.floor((yz[:, 1] - lo[1]) / cell_m).astype(np.int64)
    grid[rows, cols] = True
    grid = ndimage.binary_closing(np.pad(grid, 3), iterations=3)[3:-3, 3:-3]  # handle holes
    labels, _ = ndimage.label(grid)
    img = _PlaneImage(
        n,
        off,
        X,
        float(lo[0]) - 0.5 * cell_m,
        float(lo[1]) + int(size[1]) * cell_m + 0.5 * cell_m,
        cell_m,
        np.zeros((1, 1)),
        np.zeros((1, 1), dtype=bool),
    )
    out: list[DoorCandidate] = []
    for lab, sl in enumerate(ndimage.find_objects(labels), start=1):
        if sl is None:
            continue
        h = (sl[0].stop - sl[0].start) * cell_m
        w = (sl[1].stop - sl[1].start) * cell_m
        if min(w, h) < min_size_m or w > max_width_m or h > max_height_m:
            continue
        fill = float(np.mean(labels[sl] == lab))
        if fill < min_fill:
            continue
        out.append(
            _candidate(
                img,
                K,
                X_world_camera,
                c0=sl[1].start,
                c1=sl[1].stop,
                r0=sl[0].start,
                r1=sl[0].stop,
                score=fill,
            )
        )
    return out


def _plane_image(
    n: FloatArray,
    off: float,
    member_points: FloatArray,
    members: BoolArray,
    gray: FloatArray,
    *,
    K: FloatArray,
    X_world_camera: Pose,
    res: float,
) -> _PlaneImage | None:
    """Fronto-parallel image of a plane, sampled from the camera image (inverse warping)."""
    X = plane_frame(n, n * off)
    R = X.rotation_matrix()
    yz = (member_points - X.position) @ R[:, 1:]
    lo = np.percentile(yz, 0.5, axis=0) - 0.08
    hi = np.percentile(yz, 99.5, axis=0) + 0.08
    size = np.ceil((hi - lo) / res).astype(np.int64)
    if np.any(size < 8) or np.prod(size) > 4_000_000:
        return None
    ny, nz = int(size[0]), int(size[1])
    # row r of the plane image is height z0 + (nz - 1 - r) * res (up is up in the image)
    ys = lo[0] + (np.arange(ny) + 0.5) * res
    zs = lo[1] + (nz - np.arange(nz) - 0.5) * res
    Y, Z = np.meshgrid(ys, zs)
    cells = X.position + Y[..., None] * R[:, 1] + Z[..., None] * R[:, 2]
    cam = transform(X_world_camera.inverse(), cells.reshape(-1, 3)).reshape(nz, ny, 3)
    h, w = gray.shape
    with np.errstate(invalid="ignore", divide="ignore"):
        u = K[0, 0] * cam[..., 0] / cam[..., 2] + K[0, 2]
        v = K[1, 1] * cam[..., 1] / cam[..., 2] + K[1, 2]
    inside = (cam[..., 2] > 0.05) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    ui = np.clip(np.round(np.where(inside, u, 0)), 0, w - 1).astype(np.int64)
    vi = np.clip(np.round(np.where(inside, v, 0)), 0, h - 1).astype(np.int64)
    member_img = ndimage.binary_dilation(members, iterations=12)
    mask = ndimage.binary_dilation(inside & member_img[vi, ui], iterations=3) & inside
    # (normals are smeared ~10 px around depth edges: the dilation brings the border back)
    # bilinear sampling keeps thin gaps between fronts visible in the plane image
    sample = ndimage.map_coordinates(
        gray, [np.where(inside, v, 0), np.where(inside, u, 0)], order=1, mode="nearest"
    )
    return _PlaneImage(n, off, X, float(lo[0]), float(hi[1]), res, sample, mask)


def _line_positions(
    edges: BoolArray, raw: BoolArray, *, max_gap: int, min_length: int
) -> list[int]:
    """Rows of ``edges`` that carry a long horizontal run, one per line.

    ``edges`` is the edge map dilated across the lines; ties between the rows of one
    dilated band are broken by the raw (undilated) edge count, i.e. the line's own row.
    """
    best = np.zeros(edges.shape[0])
    for r in range(edges.shape[0]):
        runs = runs_1d(edges[r], max_gap=max_gap, min_length=min_length)
        if runs:
            best[r] = max(e - s for s, e in runs) + 1e-3 * float(np.count_nonzero(raw[r]))
    rows: list[int] = []
    for r in np.argsort(-best, kind="stable"):
        if best[r] <= 0 or len(rows) >= 30:
            break
        if all(abs(int(r) - q) > 2 for q in rows):  # one line per edge (gaps give two)
            rows.append(int(r))
    return sorted(rows)


def _rectangles(
    img: _PlaneImage,
    K: FloatArray,
    X_world_camera: Pose,
    *,
    min_size_m: float,
    max_width_m: float,
    max_height_m: float,
    min_coverage: float,
) -> list[DoorCandidate]:
    res = img.res
    edges = canny(img.gray, sigma=1.0, low=2.0, high=5.0, mask=img.mask)
    g = ndimage.gaussian_filter(img.gray, 1.0)
    gx = ndimage.sobel(g, axis=1)
    gz = ndimage.sobel(g, axis=0)
    horizontal = edges & (np.abs(gz) >= np.abs(gx))
    vertical = edges & (np.abs(gx) > np.abs(gz))
    # two cells of tolerance across each line
    h_tol = ndimage.binary_dilation(horizontal, structure=np.ones((5, 1), dtype=bool))
    v_tol = ndimage.binary_dilation(vertical, structure=np.ones((1, 5), dtype=bool))
    min_len = max(4, round(0.6 * min_size_m / res))
    rows = _line_positions(h_tol, horizontal, max_gap=3, min_length=min_len)
    cols = _line_positions(v_tol.T, vertical.T, max_gap=3, min_length=min_len)
    if len(rows) < 2 or len(cols) < 2:
        return []
    # prefix sums for O(1) coverage of any side
    h_cum = np.concatenate([np.zeros((h_tol.shape[0], 1)), np.cumsum(h_tol, axis=1)], axis=1)
    v_cum = np.concatenate([np.zeros((1, v_tol.shape[1])), np.cumsum(v_tol, axis=0)], axis=0)

    def h_cov(r: int, c0: int, c1: int) -> float:
        return float(h_cum[r, c1 + 1] - h_cum[r, c0]) / (c1 - c0 + 1)

    def v_cov(c: int, r0: int, r1: int) -> float:
        return float(v_cum[r1 + 1, c] - v_cum[r0, c]) / (r1 - r0 + 1)

    min_cells = round(min_size_m / res)
    margin = max(2, round(0.02 / res))
    out: list[DoorCandidate] = []
    for i, c0 in enumerate(cols):
        for c1 in cols[i + 1 :]:
            width = (c1 - c0) * res
            if c1 - c0 < min_cells or width > max_width_m:
                continue
            for j, r0 in enumerate(rows):  # r0 = top (rows grow downwards)
                for r1 in rows[j + 1 :]:
                    height = (r1 - r0) * res
                    if r1 - r0 < min_cells or height > max_height_m:
                        continue
                    cov = (
                        h_cov(r0, c0, c1),
                        h_cov(r1, c0, c1),
                        v_cov(c0, r0, r1),
                        v_cov(c1, r0, r1),
                    )
                    # one side may be weak (a hinge side against a similar colour)
                    if min(cov) < 0.5 or float(np.mean(cov)) < min_coverage:
                        continue
                    split = any(
                        r0 + margin < r < r1 - margin and h_cov(r, c0, c1) >= min_coverage
                        for r in rows
                    ) or any(
                        c0 + margin < c < c1 - margin and v_cov(c, r0, r1) >= min_coverage
                        for c in cols
                    )
                    if split:
                        continue
                    out.append(
                        _candidate(
                            img,
                            K,
                            X_world_camera,
                            c0=c0,
                            c1=c1,
                            r0=r0,
                            r1=r1,
                            score=float(np.mean(cov)),
                        )
                    )
    return out


def _candidate(
    img: _PlaneImage,
    K: FloatArray,
    X_world_camera: Pose,
    *,
    c0: int,
    c1: int,
    r0: int,
    r1: int,
    score: float,
) -> DoorCandidate:
    res = img.res
    y0, y1 = img.y0 + (c0 + 0.5) * res, img.y0 + (c1 + 0.5) * res
    z_top, z_bot = img.z0 - (r0 + 0.5) * res, img.z0 - (r1 + 0.5) * res
    R = img.X_world_plane.rotation_matrix()
    base = img.X_world_plane.position
    corners_yz = np.array([[y0, z_bot], [y1, z_bot], [y1, z_top], [y0, z_top]])
    corners = base + corners_yz[:, :1] * R[:, 1] + corners_yz[:, 1:] * R[:, 2]
    centre = corners.mean(axis=0)
    X_world_door = Pose(centre, img.X_world_plane.quaternion)
    cam = transform(X_world_camera.inverse(), corners)
    px = np.column_stack(
        [
            K[0, 0] * cam[:, 0] / cam[:, 2] + K[0, 2],
            K[1, 1] * cam[:, 1] / cam[:, 2] + K[1, 2],
        ]
    )
    front = cast(FrontPlane, ScenePlane.from_polygon("front", img.normal, corners, 0))
    return DoorCandidate(
        X_world_door,
        (c1 - c0) * res,
        (r1 - r0) * res,
        corners,
        px,
        score,
        front,
    )


def _dedupe(cands: list[DoorCandidate], tol_m: float = 0.03) -> list[DoorCandidate]:
    kept: list[DoorCandidate] = []
    for c in cands:
        if not any(
            np.max(np.linalg.norm(c.corners_world - k.corners_world, axis=1)) < tol_m for k in kept
        ):
            kept.append(c)
    return kept
