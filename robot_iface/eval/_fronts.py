"""Front planes from the prior map, refined against the robot's own depth data.

The prior map gives each front's pose with a few centimetres of error; a handle stands only
4 cm out of its front, so the plane the handle detectors measure against is re-fitted to
the points the camera sees near the prior plane (a robust least-squares fit that trims
the handles and other outliers away). Only the robot's data and the map are used.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np

from articulation import FloatArray, Pose
from mapping import FrontPlane, ScenePlane

__all__ = ["front_from_prior", "refine_front"]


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
