"""Split a furniture-front plane into the individual fronts (drawers, doors) along its seams.

Adjacent fronts are coplanar, so plane segmentation returns one patch per counter run. The
gaps between fronts are only a few millimetres wide, far below the fused cloud's voxel, but
each full-resolution frame shows them: pixels just behind the plane (the carcass seen
through the gap) and colour edges (the gap's shadow line). Both are accumulated in a fine
grid on the plane, and the plane is cut recursively (guillotine, "XY cut") along the grid
column or row whose cells are seams over most of the region's height or width.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from articulation import Pose
from articulation.errors import DegenerateDataError, InvalidInputError
from mapping._cloud import pixel_rays_camera
from mapping._handles import _projected_bbox
from mapping._image import canny, canny_colour, to_gray
from mapping._planes import FrontPlane, SceneLayout, ScenePlane, _patch_from_points
from mapping._validate import check_depth, check_intrinsics, check_positive, check_rgb


def _check_fraction(value: float, name: str) -> float:
    v = float(value)
    if not 0.0 < v <= 1.0:
        raise InvalidInputError(f"{name} must lie in (0, 1] (got {value!r})")
    return v


def _check_non_negative(value: float, name: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and v >= 0.0):
        raise InvalidInputError(f"{name} must be finite and >= 0 (got {value!r})")
    return v


BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]

#: Per side of a leaf box (r0, r1, c0, c1): the bound it may grow to (a cut line), or None.
_Claims = tuple[int | None, int | None, int | None, int | None]

#: A frame for :func:`split_front`: depth (H, W) metres, rgb (H, W, 3) uint8 or None,
#: K (3, 3), X_world_camera.
Frame = tuple[npt.ArrayLike, npt.ArrayLike | None, npt.ArrayLike, Pose]


@dataclass(frozen=True, slots=True, eq=False)
class _Evidence:
    """Per-cell counts on a front's grid (rows = y, columns = z in the plane)."""

    y0: float
    z0: float
    cell: float
    n_on: IntArray  # pixels on the plane
    n_seam: IntArray  # seam pixels (behind the plane, or a colour edge on it)
    n_busy: IntArray  # pixels in front of the plane or without depth (handles, holes)
    n_near: IntArray  # pixels within 3 cm of the plane (either side)
    s_near: FloatArray  # sum of their signed distances (> 0: in front), metres


def _accumulate(
    front: ScenePlane,
    frames: Sequence[Frame],
    *,
    cell_m: float,
    on_m: float,
    behind_m: float,
    max_depth_m: float,
    depth_sigma_k: float = 0.0,
    colour_edges: bool = True,
    edge_cache: dict[tuple[int, bool], BoolArray] | None = None,
) -> _Evidence:
    lo = front.polygon_plane.min(axis=0) - 0.03
    hi = front.polygon_plane.max(axis=0) + 0.03
    shape = tuple(int(s) for s in np.ceil((hi - lo) / cell_m).astype(np.int64) + 1)
    n_on = np.zeros(shape[0] * shape[1], dtype=np.int64)
    n_seam = np.zeros_like(n_on)
    n_busy = np.zeros_like(n_on)
    n_near = np.zeros_like(n_on)
    s_near = np.zeros(n_on.size, dtype=np.float64)
    Rp = front.X_world_plane.rotation_matrix()
    for index, (depth, rgb, K, X_world_camera) in enumerate(frames):
        d_full = check_depth(depth)
        k = check_intrinsics(K)
        box = _projected_bbox(front, k, X_world_camera, d_full.shape)
        if box is None:
            continue
        v0, v1, u0, u1 = box
        d = d_full[v0:v1, u0:u1]
        R = X_world_camera.rotation_matrix()
        origin = X_world_camera.position
        rays = pixel_rays_camera(k, d_full.shape)[v0:v1, u0:u1].reshape(-1, 3) @ R.T
        # ray-plane intersection for every pixel (also those without depth)
        denom = rays @ front.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t_plane = (front.offset - origin @ front.normal) / denom
        facing = (denom < -1e-6) & (t_plane > 0) & (t_plane < max_depth_m)
        if not facing.any():
            continue
        t_plane = np.where(facing, t_plane, 0.0)
        hit = origin + t_plane[:, None] * rays
        yz = (hit - front.X_world_plane.position) @ Rp[:, 1:]
        cells = np.floor((yz - lo) / cell_m).astype(np.int64)
        inside = (
            facing
            & (cells[:, 0] >= 0)
            & (cells[:, 0] < shape[0])
            & (cells[:, 1] >= 0)
            & (cells[:, 1] < shape[1])
        )
        if not inside.any():
            continue
        z = d.reshape(-1)
        valid = np.isfinite(z) & (z > 0)
        with np.errstate(invalid="ignore"):
            sd = np.where(valid, (z - t_plane) * denom, np.nan)  # > 0: in front of the plane
        on = inside & valid & (np.abs(sd) < on_m)
        # the carcass seen through a gap (at 2 m the sensor's disparity steps are ~1 cm, so
        # this cue is noisy far away; the colour edges carry most of the evidence)
        # behind by more than 3 sigma of the depth noise (sigma = depth_sigma_k z^2)
        behind_at = np.maximum(behind_m, 3.0 * depth_sigma_k * z * z)
        behind = inside & valid & (sd < -behind_at) & (sd > -0.15)
        busy = inside & (~valid | ((sd >= on_m) & (sd < 0.15)))
        seam = behind.copy()
        if rgb is not None:
            key = (index, colour_edges)
            if edge_cache is not None and key in edge_cache:
                edges_full = edge_cache[key]
            else:
                img = check_rgb(rgb, d_full.shape)
                if colour_edges:
                    edges_full = canny_colour(img, low=4.0, high=10.0)
                else:
                    edges_full = canny(to_gray(img), low=4.0, high=10.0)
                if edge_cache is not None:
                    edge_cache[key] = edges_full
            seam |= edges_full[v0:v1, u0:u1].reshape(-1) & on
        flat = cells[:, 0] * shape[1] + cells[:, 1]
        n_on += np.bincount(flat[on], minlength=n_on.size)
        n_seam += np.bincount(flat[seam], minlength=n_on.size)
        n_busy += np.bincount(flat[busy], minlength=n_on.size)
        near = inside & valid & (np.abs(sd) < 0.03)
        n_near += np.bincount(flat[near], minlength=n_on.size)
        s_near += np.bincount(flat[near], weights=sd[near], minlength=n_on.size)
    return _Evidence(
        float(lo[0]),
        float(lo[1]),
        cell_m,
        n_on.reshape(shape),
        n_seam.reshape(shape),
        n_busy.reshape(shape),
        n_near.reshape(shape),
        s_near.reshape(shape),
    )


def _line_scores(seam: BoolArray, valid: BoolArray, axis: int) -> FloatArray:
    """Per line across ``axis``: the fraction of its valid cells that are seams (+-2 lines).

    Lines with fewer than half the valid cells of the fullest line score 0.
    """
    s = np.moveaxis(seam, axis, 0)
    v = np.moveaxis(valid, axis, 0)
    s_near = ndimage.maximum_filter1d(s.astype(np.uint8), size=5, axis=0).astype(bool)
    den = np.count_nonzero(v, axis=1)
    num = np.count_nonzero(s_near & v, axis=1)
    if den.max(initial=0) == 0:
        return np.zeros(len(den))
    return np.where(den >= 0.5 * den.max(), num / np.maximum(den, 1), 0.0)


def _best_cut(
    seam: BoolArray,
    valid: BoolArray,
    axis: int,
    *,
    min_side: int,
    min_score: float,
    allowed: BoolArray | None = None,
) -> tuple[int, float] | None:
    """Best cut (index along ``axis``, score): a line of cells across the other axis.

    ``allowed``: optional mask of the indices a cut may take.
    """
    # cut perpendicular to ``axis``: a cut at index j separates [:j] and [j+1:] along axis
    score = _line_scores(seam, valid, axis)
    if allowed is not None:
        score = np.where(allowed, score, 0.0)
    occupied = np.count_nonzero(np.moveaxis(valid, axis, 0), axis=1) > 0
    cum = np.cumsum(occupied)
    total = int(cum[-1]) if len(cum) else 0
    best: tuple[int, float] | None = None
    for j in np.argsort(-score):
        if score[j] < min_score:
            break
        before = int(cum[j - 2]) if j >= 2 else 0
        after = total - int(cum[min(j + 1, len(cum) - 1)])
        if before >= min_side and after >= min_side:
            best = (int(j), float(score[j]))
            break
    return best


def _between_handles(
    handles: Sequence[tuple[int, int]], box: tuple[int, int, int, int], axis: int, margin: int
) -> BoolArray | None:
    """Cut indices (along ``axis``, box-relative) with handles of the box on both sides."""
    r0, r1, c0, c1 = box
    inside = [(r - r0, c - c0) for r, c in handles if r0 <= r < r1 and c0 <= c < c1]
    if len(inside) < 2:
        return None
    size = (r1 - r0) if axis == 0 else (c1 - c0)
    pos = np.array(sorted(h[axis] for h in inside))
    j = np.arange(size)
    below = np.searchsorted(pos, j - margin, side="left")  # handles at < j - margin
    above = len(pos) - np.searchsorted(pos, j + margin, side="right")  # handles at > j + margin
    near = np.any(np.abs(pos[None, :] - j[:, None]) <= margin, axis=1)
    ok: BoolArray = (below > 0) & (above > 0) & ~near
    return ok if ok.any() else None


def _trim_depth(off: BoolArray, ok: BoolArray, limit: int) -> int:
    """How many border lines to trim: the deepest line k (<= ``limit``) from the border
    that is off the plane, with at least 60 % of the lines up to it off or unobserved (a
    mixed line may sit between the border and the strip)."""
    for k in range(limit, 0, -1):
        if off[k - 1] and float(np.mean(off[:k] | ~ok[:k])) >= 0.6:
            return k
    return 0


def _trim_off_plane(
    ev: _Evidence, box: tuple[int, int, int, int], *, step_m: float, max_fraction: float = 0.4
) -> tuple[int, int, int, int]:
    """Shrink a leaf box by its border rows / columns that stand off the leaf's own plane.

    A counter top's lip just above a drawer front (1 cm proud of it) or a plinth recessed
    below it is coplanar within the cut's tolerance, but the mean signed distance of a
    whole grid line (hundreds of pixels) tells it apart at the sensor's noise. Border
    lines whose mean lies more than ``step_m`` from the leaf's median are removed, up to
    ``max_fraction`` of the box per side.
    """
    r0, r1, c0, c1 = box
    n, sm = ev.n_near[r0:r1, c0:c1], ev.s_near[r0:r1, c0:c1]
    for axis in (0, 1):  # 0: per row (y lines), 1: per column (z lines)
        counts = n.sum(axis=1 - axis)
        sums = sm.sum(axis=1 - axis)
        ok = counts >= 20
        if np.count_nonzero(ok) < 4:
            continue
        means = np.where(ok, sums / np.maximum(counts, 1), np.nan)
        ref = float(np.nanmedian(means))
        off = ok & (np.abs(means - ref) > step_m)
        size = len(means)
        limit = int(max_fraction * size)

        lo = _trim_depth(off, ok, limit)
        hi = size - _trim_depth(off[::-1], ok[::-1], limit)
        if axis == 0:
            r0, r1 = r0 + lo, r0 + hi
            n, sm = n[lo:hi], sm[lo:hi]
        else:
            c0, c1 = c0 + lo, c0 + hi
            n, sm = n[:, lo:hi], sm[:, lo:hi]
    return r0, r1, c0, c1


def _cut(
    seam: BoolArray,
    valid: BoolArray,
    observed: BoolArray,
    box: tuple[int, int, int, int],
    *,
    min_side: int,
    min_score: float,
    handles: Sequence[tuple[int, int]] = (),
    handle_score: float = 0.3,
    handle_margin: int = 8,
    depth: int = 0,
    claims: _Claims = (None, None, None, None),
) -> list[tuple[tuple[int, int, int, int], _Claims]]:
    """Recursive guillotine cut of ``box`` = (r0, r1, c0, c1) into leaf boxes.

    A box holding two handles (grid cells) must hold two fronts: it is cut between them
    along the best line scoring at least ``handle_score`` (a weaker seam than
    ``min_score``), at least ``handle_margin`` cells from either handle.

    Returns each leaf with its claims (r0, r1, c0, c1; ``None`` where the side is not a
    cut): the box a side made by a cut may grow to, up to the cut line's centre (the
    seam band of 5 cells cut away belongs half to either front).
    """
    r0, r1, c0, c1 = box
    obs = observed[r0:r1, c0:c1]
    if not obs.any():
        return []
    rows = np.flatnonzero(obs.any(axis=1))
    cols = np.flatnonzero(obs.any(axis=0))
    r0, r1, c0, c1 = r0 + rows[0], r0 + rows[-1] + 1, c0 + cols[0], c0 + cols[-1] + 1
    if depth > 12:
        return [((r0, r1, c0, c1), claims)]
    s, v = seam[r0:r1, c0:c1], valid[r0:r1, c0:c1]
    options = []
    for axis in (0, 1):
        found = _best_cut(s, v, axis, min_side=min_side, min_score=min_score)
        if found is not None:
            options.append((found[1], axis, found[0]))
    if not options and handles:
        for axis in (0, 1):
            allowed = _between_handles(handles, (r0, r1, c0, c1), axis, handle_margin)
            if allowed is None:
                continue
            found = _best_cut(
                s, v, axis, min_side=min_side, min_score=handle_score, allowed=allowed
            )
            if found is not None:
                options.append((found[1], axis, found[0]))
    if not options:
        return [((r0, r1, c0, c1), claims)]
    _, axis, j = max(options)
    a0, a1, b0, b1 = claims
    if axis == 0:
        first, second = (r0, r0 + j - 2, c0, c1), (r0 + j + 3, r1, c0, c1)
        first_claims, second_claims = (a0, r0 + j, b0, b1), (r0 + j + 1, a1, b0, b1)
    else:
        first, second = (r0, r1, c0, c0 + j - 2), (r0, r1, c0 + j + 3, c1)
        first_claims, second_claims = (a0, a1, b0, c0 + j), (a0, a1, c0 + j + 1, b1)
    return [
        leaf
        for part, part_claims in ((first, first_claims), (second, second_claims))
        for leaf in _cut(
            seam,
            valid,
            observed,
            part,
            min_side=min_side,
            min_score=min_score,
            handles=handles,
            handle_score=handle_score,
            handle_margin=handle_margin,
            depth=depth + 1,
            claims=part_claims,
        )
    ]


def _grow_to_claims(
    box: tuple[int, int, int, int],
    trimmed: tuple[int, int, int, int],
    claims: _Claims,
) -> tuple[int, int, int, int]:
    """``trimmed`` with each side the off-plane trim left where the cut put it moved out
    to that cut's claim (a side the trim moved, or that no cut made, stays)."""
    out = list(trimmed)
    for k, claim in enumerate(claims):
        if claim is None or trimmed[k] != box[k]:
            continue
        out[k] = min(claim, box[k]) if k in (0, 2) else max(claim, box[k])
    return out[0], out[1], out[2], out[3]


def split_front(
    front: ScenePlane,
    frames: Sequence[Frame],
    *,
    cell_m: float = 0.005,
    on_m: float = 0.012,
    behind_m: float = 0.01,
    depth_sigma_k: float = 0.0012,
    seam_ratio: float = 0.1,
    min_score: float = 0.6,
    min_front_m: float = 0.08,
    max_depth_m: float = 3.0,
    off_plane_m: float = 0.005,
    handles_world: npt.ArrayLike | None = None,
    handle_score: float = 0.3,
    grow_to_cuts: bool = True,
    colour_edges: bool = True,
    _edge_cache: dict[tuple[int, bool], BoolArray] | None = None,
) -> list[FrontPlane]:
    """Split one front plane into the fronts separated by seams (gaps between fronts).

    Every pixel of every frame is intersected with the plane and binned in a grid of
    ``cell_m`` in the plane's (y, z) coordinates: "on" if its depth lies within ``on_m``
    of the plane, "seam" if it lies more than ``behind_m`` behind it (the carcass seen
    through a gap) or is a Canny edge of the colour image on the plane, "busy" if it lies
    in front of the plane or has no depth (handles and their holes). A cell is a seam when
    at least ``seam_ratio`` of its pixels are seams. The plane's box is then cut
    recursively along the grid row or column (a straight seam parallel to a plane axis)
    whose valid cells (observed, not within 3 cm of busy cells) are seams (within +-2
    cells) in at least ``min_score`` of the rows / columns; the best-scoring cut first,
    each side shrunk to its observed cells. Cuts may leave thin strips (a counter lip
    above the fronts): leaves narrower or lower than ``min_front_m`` are dropped. Each leaf
    loses the border rows / columns whose mean signed distance lies more than
    ``off_plane_m`` from the leaf's (a counter lip 1 cm proud; 0 disables it).

    ``handles_world`` (optional (N, 3) detected handle centres, metres, world frame): one
    front holds one handle, so a region holding two is cut between them along its best
    line even when that line's seam score is only ``handle_score`` (the seam between two
    fronts is often only partly seen).

    Parameters
    ----------
    front : a vertical plane from :func:`mapping.classify_planes` (usually a front).
    frames : ``(depth (H, W) metres, rgb (H, W, 3) uint8 or None, K (3, 3),
        X_world_camera)``; without colour only the depth cue is used.
    max_depth_m : pixels whose ray meets the plane further than this are ignored (the
        seam is then too thin for the sensor), metres.

    Returns
    -------
    One ``FrontPlane`` per leaf, with the front's normal and offset and a polygon from the
    leaf's observed cells; ``[front]`` (as a front) when no cut is found; ``[]`` when no
    frame sees the plane.
    """
    cell = check_positive(cell_m, "cell_m")
    _check_fraction(seam_ratio, "seam_ratio")
    _check_fraction(min_score, "min_score")
    check_positive(min_front_m, "min_front_m")
    ev = _accumulate(
        front,
        frames,
        cell_m=cell,
        on_m=check_positive(on_m, "on_m"),
        behind_m=check_positive(behind_m, "behind_m"),
        max_depth_m=check_positive(max_depth_m, "max_depth_m"),
        depth_sigma_k=_check_non_negative(depth_sigma_k, "depth_sigma_k"),
        colour_edges=bool(colour_edges),
        edge_cache=_edge_cache,
    )
    total = ev.n_on + ev.n_seam + ev.n_busy
    on_cells = ev.n_on >= 0.3 * np.maximum(total, 1)
    on_cells &= ev.n_on > 0
    if not on_cells.any():
        return []
    seam = (ev.n_seam > 0) & (ev.n_seam >= seam_ratio * np.maximum(total, 1))
    busy = ev.n_busy > np.maximum(ev.n_on, 1)
    near_busy = ndimage.binary_dilation(busy, iterations=max(1, round(0.03 / cell)))
    # the front: cells on the plane, with the seams between them and the holes handles
    # leave closed (a region of seams alone, e.g. the plinth behind the plane, is not)
    observed = ndimage.binary_closing(on_cells | busy, iterations=2) & (
        ndimage.binary_dilation(on_cells, iterations=3)
    )
    valid = (on_cells | seam) & observed & ~near_busy
    handle_cells: list[tuple[int, int]] = []
    if handles_world is not None:
        hw = np.asarray(handles_world, dtype=np.float64).reshape(-1, 3)
        near = np.abs(front.signed_distance(hw)) < 0.1
        yz = front.to_plane(hw[near])[:, 1:]
        cells = np.floor((yz - [ev.y0, ev.z0]) / cell).astype(np.int64)
        handle_cells = [
            (int(r), int(c)) for r, c in cells if 0 <= r < seam.shape[0] and 0 <= c < seam.shape[1]
        ]
    leaves = _cut(
        seam,
        valid,
        observed,
        (0, seam.shape[0], 0, seam.shape[1]),
        min_side=2,
        min_score=min_score,
        handles=handle_cells,
        handle_score=handle_score,
    )
    out: list[FrontPlane] = []
    min_cells = max(2, round(min_front_m / cell))
    for leaf, claims in leaves:
        trimmed = _trim_off_plane(ev, leaf, step_m=off_plane_m) if off_plane_m else leaf
        r0, r1, c0, c1 = _grow_to_claims(leaf, trimmed, claims) if grow_to_cuts else trimmed
        if r1 - r0 < min_cells or c1 - c0 < min_cells:
            continue
        sub = observed[r0:r1, c0:c1]
        rr, cc = np.nonzero(sub)
        y = ev.y0 + (rr + r0 + 0.5) * cell
        z = ev.z0 + (cc + c0 + 0.5) * cell
        pts = front.from_plane(np.column_stack([np.zeros(len(y)), y, z]))
        n_points = int(ev.n_on[r0:r1, c0:c1].sum())
        try:
            patch = _patch_from_points("front", front.normal, pts, n_points)
        except DegenerateDataError:
            continue
        assert isinstance(patch, FrontPlane)
        out.append(patch)
    if len(out) <= 1 and len(leaves) <= 1:
        return [front if isinstance(front, FrontPlane) else _as_front(front)]
    return out


def _as_front(plane: ScenePlane) -> FrontPlane:
    p = plane.with_kind("front")
    assert isinstance(p, FrontPlane)
    return p


def split_fronts(
    layout: SceneLayout,
    frames: Sequence[Frame],
    *,
    min_height_m: float = 0.1,
    handles_world: npt.ArrayLike | None = None,
    **kwargs: float,
) -> SceneLayout:
    """The layout with every front split into individual fronts (:func:`split_front`).

    Fronts lower than ``min_height_m`` after the split (a plinth's face, a counter top's
    lip) are dropped: no drawer or door is that low. ``handles_world`` ((N, 3) detected
    handle centres, optional) and ``kwargs`` go to :func:`split_front`.
    """
    check_positive(min_height_m, "min_height_m")
    cache: dict[tuple[int, bool], BoolArray] = {}  # colour edges of each frame, computed once
    fronts: list[FrontPlane] = []
    for f in layout.fronts:
        parts = split_front(
            f,
            frames,
            handles_world=handles_world,
            _edge_cache=cache,
            **kwargs,  # type: ignore[arg-type]
        )
        fronts.extend(p for p in parts if p.extent[1] >= min_height_m)
    return SceneLayout(
        floor=layout.floor,
        ceiling=layout.ceiling,
        walls=layout.walls,
        fronts=tuple(fronts),
        surfaces=layout.surfaces,
        others=layout.others,
    )
