"""Front planes from the prior map, refined against the robot's own depth data.

The prior map gives each front's pose with a few centimetres of error; a handle stands only
4 cm out of its front, so the plane the handle detectors measure against is re-fitted to
the points the camera sees near the prior plane (a robust least-squares fit that trims
the handles and other outliers away). Only the robot's data and the map are used.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from articulation import FloatArray, Pose
from mapping import FrontPlane, ScenePlane

__all__ = ["FrontMatch", "front_from_prior", "front_iou", "match_fronts", "refine_front"]


def front_from_prior(
    X_world_front: Pose, size: Sequence[float], *, n_points: int = 0
) -> FrontPlane:
    """The front plane of a map object: its rectangle (width, height) at ``X_world_front``.

    ``X_world_front``: x out of the front, y to the right of a person facing it, z up.
    """
    w, h = float(size[0]), float(size[1])
    corners = np.array(
        [[0.0, -w / 2, -h / 2], [0.0, w / 2, -h / 2], [0.0, w / 2, h / 2], [0.0, -w / 2, h / 2]]
    )
    poly = X_world_front.transform_points(corners)
    normal = X_world_front.rotation_matrix()[:, 0]
    plane = ScenePlane.from_polygon("front", normal, poly, n_points).with_kind("front")
    return cast(FrontPlane, plane)


def refine_front(
    X_world_front: Pose,
    size: Sequence[float],
    points_world: FloatArray,
    *,
    search_m: float = 0.07,
    grow_m: float = 0.04,
    min_points: int = 80,
    iterations: int = 4,
) -> FrontPlane:
    """Re-fit a prior front plane to the observed points near it.

    Points within ``search_m`` of the prior plane whose projection falls inside the prior
    rectangle grown by ``grow_m`` are fitted by least squares, trimming points farther
    than max(8 mm, 3 median absolute deviations) from the fit at each of ``iterations``
    rounds (the handles stand 3 to 5 cm out, so they are trimmed). The refined plane keeps
    the prior rectangle projected onto it. With fewer than ``min_points`` points the
    prior plane is returned unchanged.

    Parameters
    ----------
    points_world : (N, 3) float64, metres, world frame.
    """
    prior = front_from_prior(X_world_front, size)
    pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < min_points:
        return prior
    near = np.abs(prior.signed_distance(pts)) < search_m
    near &= prior.contains(pts, margin_m=-grow_m)
    sel = pts[near]
    if len(sel) < min_points:
        return prior
    normal = prior.normal.copy()
    centre = sel.mean(axis=0)
    for _ in range(iterations):
        centre = sel.mean(axis=0)
        _, _, vt = np.linalg.svd(sel - centre, full_matrices=False)
        n = vt[2]
        if n @ prior.normal < 0:
            n = -n
        normal = n
        resid = np.abs((sel - centre) @ normal)
        mad = float(np.median(resid))
        keep = resid < max(0.008, 3.0 * 1.4826 * mad)
        if keep.sum() < min_points:
            break
        sel = sel[keep]
    if float(normal @ prior.normal) < np.cos(np.radians(10.0)):
        return prior  # a fit this far off is not the front
    offset = float(centre @ normal)
    poly = prior.polygon_world
    poly = poly - ((poly @ normal) - offset)[:, None] * normal[None, :]
    plane = ScenePlane.from_polygon("front", normal, poly, len(sel)).with_kind("front")
    return cast(FrontPlane, plane)


# --- evaluation: detected fronts against the spec (ground truth, evaluation side only) ------


def _clip(poly: FloatArray, axis: int, bound: float, keep_below: bool) -> FloatArray:
    """Sutherland-Hodgman: clip a 2D polygon (M, 2) by one axis-aligned half plane."""
    out: list[FloatArray] = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina = (a[axis] <= bound) if keep_below else (a[axis] >= bound)
        inb = (b[axis] <= bound) if keep_below else (b[axis] >= bound)
        if ina:
            out.append(a)
        if ina != inb:
            t = (bound - a[axis]) / (b[axis] - a[axis])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 2)


def _area(poly: FloatArray) -> float:
    if len(poly) < 3:
        return 0.0
    y, z = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(y, np.roll(z, -1)) - np.dot(z, np.roll(y, -1))))


def front_iou(
    front: ScenePlane,
    X_world_front: Pose,
    size: Sequence[float],
    *,
    max_angle_deg: float = 10.0,
    max_offset_m: float = 0.05,
) -> float:
    """Intersection over union of a detected front's polygon and a true front rectangle.

    The polygon is expressed in the true front's frame (``X_world_front``: x out of the
    front, y to the right of a person facing it, z up; rectangle ``size`` = (width,
    height), metres, centred on the origin) and its in-plane coordinates are compared.
    0 when the planes disagree by more than ``max_angle_deg`` or the polygon's centre lies
    more than ``max_offset_m`` off the true plane.
    """
    R = X_world_front.rotation_matrix()
    if float(front.normal @ R[:, 0]) < np.cos(np.radians(max_angle_deg)):
        return 0.0
    local = (np.asarray(front.polygon_world) - X_world_front.position) @ R
    if abs(float(local[:, 0].mean())) > max_offset_m:
        return 0.0
    w, h = float(size[0]), float(size[1])
    poly = local[:, 1:]
    inter = poly
    for axis, bound, below in (
        (0, w / 2, True),
        (0, -w / 2, False),
        (1, h / 2, True),
        (1, -h / 2, False),
    ):
        inter = _clip(inter, axis, bound, below)
        if len(inter) < 3:
            return 0.0
    a_int = _area(inter)
    union = _area(poly) + w * h - a_int
    return a_int / union if union > 0 else 0.0


@dataclass(frozen=True, slots=True, eq=False)
class FrontMatch:
    """A true front and the detected front assigned to it (one-to-one).

    Attributes
    ----------
    name : the true front's name.  iou : intersection over union in [0, 1] (0: unmatched).
    front : the assigned detected front, or ``None``.  right : ``iou >= min_iou``.
    """

    name: str
    iou: float
    front: ScenePlane | None
    right: bool


def match_fronts(
    fronts: Sequence[ScenePlane],
    truths: Mapping[str, tuple[Pose, Sequence[float]]],
    *,
    min_iou: float = 0.7,
) -> dict[str, FrontMatch]:
    """Assign detected fronts to true fronts one-to-one by IoU (greedy, best pair first).

    Parameters
    ----------
    fronts : detected fronts (e.g. ``mapping.split_fronts(...).fronts``).
    truths : ``{name: (X_world_front, (width, height))}`` from the simulator's spec
        (evaluation only).
    min_iou : a true front is found right when its assigned front reaches this IoU.

    Returns
    -------
    ``{name: FrontMatch}`` for every true front.
    """
    pairs = [
        (front_iou(f, X, size), name, i)
        for name, (X, size) in truths.items()
        for i, f in enumerate(fronts)
    ]
    pairs.sort(key=lambda p: -p[0])
    used_f: set[int] = set()
    out: dict[str, FrontMatch] = {}
    for iou, name, i in pairs:
        if iou <= 0.0 or name in out or i in used_f:
            continue
        used_f.add(i)
        out[name] = FrontMatch(name, iou, fronts[i], iou >= min_iou)
    for name in truths:
        out.setdefault(name, FrontMatch(name, 0.0, None, False))
    return {name: out[name] for name in truths}
