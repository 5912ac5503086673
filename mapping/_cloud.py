"""Depth images to point clouds, multi-frame fusion, voxel filtering and normals."""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from articulation import FloatArray, Pose
from articulation.errors import InvalidInputError
from mapping import _o3d
from mapping._validate import check_depth, check_intrinsics, check_points, check_positive

IntArray = npt.NDArray[np.int64]


def depth_to_points_camera(
    depth: npt.ArrayLike,
    K: npt.ArrayLike,
    *,
    min_depth_m: float = 0.0,
    max_depth_m: float = np.inf,
) -> tuple[FloatArray, IntArray]:
    """Back-project a depth image through a pinhole camera.

    Parameters
    ----------
    depth : (H, W) float, metres along the optical axis; NaN = no return.
    K : (3, 3) pinhole intrinsics (fx, fy, cx, cy in pixels).
    min_depth_m, max_depth_m : returns outside this range are dropped.

    Returns
    -------
    points_camera : (N, 3) float64, metres, camera frame (x right, y down, z forward).
    pixels : (N, 2) int64, (v, u) = (row, column) of each point.
    """
    d = check_depth(depth)
    k = check_intrinsics(K)
    valid = np.isfinite(d) & (d >= min_depth_m) & (d <= max_depth_m)
    v, u = np.nonzero(valid)
    z = d[v, u]
    x = (u - k[0, 2]) * z / k[0, 0]
    y = (v - k[1, 2]) * z / k[1, 1]
    return np.column_stack([x, y, z]), np.column_stack([v, u]).astype(np.int64)


def depth_to_points_world(
    depth: npt.ArrayLike,
    K: npt.ArrayLike,
    X_world_camera: Pose,
    *,
    min_depth_m: float = 0.0,
    max_depth_m: float = np.inf,
) -> FloatArray:
    """Back-project a depth image into the world frame: (N, 3) float64, metres.

    The same points, in the same (row-major pixel) order, as :func:`depth_to_points_camera`
    mapped by ``X_world_camera``; computed from the cached unit-depth rays in one product.
    """
    d = check_depth(depth)
    k = check_intrinsics(K)
    flat = d.reshape(-1)
    valid = np.isfinite(flat)
    if min_depth_m > 0.0 or max_depth_m < np.inf:
        with np.errstate(invalid="ignore"):
            valid &= (flat >= min_depth_m) & (flat <= max_depth_m)
    idx = np.flatnonzero(valid)
    if len(idx) == 0:
        return np.zeros((0, 3))
    rays = pixel_rays_camera(k, d.shape).reshape(-1, 3)[idx]
    out = rays @ X_world_camera.rotation_matrix().T
    out *= flat[idx, None]
    out += X_world_camera.position
    return out


def transform(X_a_b: Pose, points_b: FloatArray) -> FloatArray:
    """Map (N, 3) points from frame b to frame a (fast path, no per-call validation)."""
    if len(points_b) == 0:
        return np.zeros((0, 3))
    R = X_a_b.rotation_matrix()
    return np.asarray(points_b, dtype=np.float64) @ R.T + X_a_b.position


def pixel_rays_camera(K: FloatArray, shape: tuple[int, int]) -> FloatArray:
    """Unnormalised ray directions (H, W, 3) in the camera frame, z = 1 (read-only, cached)."""
    return _rays(tuple(float(x) for x in np.asarray(K).reshape(-1)), shape)


@lru_cache(maxsize=8)
def _rays(k: tuple[float, ...], shape: tuple[int, int]) -> FloatArray:
    K = np.array(k).reshape(3, 3)
    h, w = shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    return np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)


def voxel_filter(points: npt.ArrayLike, voxel_size_m: float) -> FloatArray:
    """Average the points of each occupied voxel of side ``voxel_size_m``.

    Parameters
    ----------
    points : (N, 3) float, metres, any frame.
    voxel_size_m : voxel side, metres, > 0.

    Returns
    -------
    (M, 3) float64, M <= N, same frame; ordered by voxel index (deterministic).
    """
    pts = check_points(points, "points")
    size = check_positive(voxel_size_m, "voxel_size_m")
    if len(pts) == 0:
        return pts
    cells = np.floor(pts / size).astype(np.int64)
    cells -= cells.min(axis=0)
    dims = cells.max(axis=0) + 1
    # one int64 key per voxel (a 1-D unique is an order of magnitude faster than axis=0)
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.column_stack(
        [np.bincount(inverse, weights=pts[:, k], minlength=len(counts)) for k in range(3)]
    )
    return np.asarray(sums / counts[:, None], dtype=np.float64)


def fuse_frames(
    frames: Sequence[tuple[npt.ArrayLike, npt.ArrayLike, Pose]],
    *,
    voxel_size_m: float = 0.02,
    max_depth_m: float = 4.0,
) -> FloatArray:
    """Fuse RGB-D depth frames taken at several head poses into one voxel-filtered cloud.

    Parameters
    ----------
    frames : sequence of ``(depth (H, W) metres, K (3, 3), X_world_camera)``.
    voxel_size_m : voxel side of the fused cloud, metres.
    max_depth_m : returns beyond this are dropped (they are the noisiest).

    Returns
    -------
    points_world : (M, 3) float64, metres, world frame.
    """
    if len(frames) == 0:
        raise InvalidInputError("fuse_frames needs at least one (depth, K, X_world_camera) frame")
    clouds = [
        depth_to_points_world(depth, K, X_world_camera, max_depth_m=max_depth_m)
        for depth, K, X_world_camera in frames
    ]
    return voxel_filter(np.concatenate(clouds, axis=0), voxel_size_m)


def estimate_normals(
    points: npt.ArrayLike, *, radius_m: float, viewpoint: npt.ArrayLike | None = None
) -> FloatArray:
    """Unit surface normals by local PCA (open3d), oriented towards ``viewpoint`` if given.

    Parameters
    ----------
    points : (N, 3) float, metres.
    radius_m : neighbourhood radius, metres (typically 3 x the voxel size).
    viewpoint : (3,) point in the same frame that normals should face (e.g. the camera).

    Returns
    -------
    (N, 3) float64 unit vectors.
    """
    pts = check_points(points, "points")
    check_positive(radius_m, "radius_m")
    if len(pts) == 0:
        return pts
    normals = _o3d.estimate_normals(pts, radius_m=radius_m)
    if viewpoint is not None:
        vp = np.asarray(viewpoint, dtype=np.float64).reshape(3)
        flip = np.einsum("ij,ij->i", normals, vp - pts) < 0
        normals[flip] *= -1
    return normals
