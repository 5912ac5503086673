"""The one place that imports open3d, lazily.

``import open3d`` fails on machines without a system ``libusb-1.0``; the ``libusb-package``
wheel ships one, which is loaded (``RTLD_GLOBAL``) before open3d so the import succeeds.
Importing ``mapping`` therefore never pulls in open3d; only the functions that need it do.
"""

from __future__ import annotations

import ctypes
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from articulation import FloatArray
from articulation.errors import ArtimapError


@cache
def open3d() -> Any:
    """Return the ``open3d`` module, preloading the bundled libusb first.

    Raises
    ------
    ArtimapError
        If open3d cannot be imported even with the bundled libusb.
    """
    try:
        import libusb_package

        path = libusb_package.get_library_path()
        if path is not None:
            ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    except (ImportError, OSError):  # fall through: a system libusb may still be present
        pass
    try:
        import open3d as o3d
    except (ImportError, OSError) as exc:
        raise ArtimapError(
            f"open3d could not be imported ({exc}); install libusb-package or libusb-1.0"
        ) from exc
    return o3d


def point_cloud(points: FloatArray) -> Any:
    """An ``open3d.geometry.PointCloud`` holding ``points`` (N, 3)."""
    o3d = open3d()
    cloud = o3d.geometry.PointCloud()
    cloud.points = o3d.utility.Vector3dVector(np.ascontiguousarray(points, dtype=np.float64))
    return cloud


def estimate_normals(points: FloatArray, *, radius_m: float, max_nn: int = 30) -> FloatArray:
    """Unit normals (N, 3) of ``points`` from a local PCA (hybrid radius / k search)."""
    o3d = open3d()
    cloud = point_cloud(points)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius_m, max_nn=max_nn))
    return np.asarray(cloud.normals, dtype=np.float64).copy()


def mesh_from_points(
    points: FloatArray, *, radius_m: float, viewpoint: FloatArray
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """Triangle mesh over ``points`` (N, 3) by ball pivoting at 1, 2 and 4 x ``radius_m``.

    Normals (local PCA over 3 x ``radius_m``) are turned to face ``viewpoint`` (3,).

    Returns
    -------
    vertices : (V, 3) float64, same frame as ``points``;  triangles : (T, 3) int64 indices.
    """
    o3d = open3d()
    cloud = point_cloud(points)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=3 * radius_m, max_nn=30))
    cloud.orient_normals_towards_camera_location(np.asarray(viewpoint, dtype=np.float64))
    radii = o3d.utility.DoubleVector([radius_m, 2 * radius_m, 4 * radius_m])
    mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(cloud, radii)
    return (
        np.asarray(mesh.vertices, dtype=np.float64).copy(),
        np.asarray(mesh.triangles, dtype=np.int64).copy(),
    )


def write_ply_cloud(path: Path, points: FloatArray) -> None:
    """Write ``points`` (N, 3) as a binary PLY point cloud."""
    o3d = open3d()
    if not o3d.io.write_point_cloud(str(path), point_cloud(points), write_ascii=False):
        raise OSError(f"open3d could not write the point cloud {path}")


def write_ply_mesh(path: Path, vertices: FloatArray, triangles: npt.NDArray[np.int64]) -> None:
    """Write a triangle mesh as a binary PLY file."""
    o3d = open3d()
    mesh = o3d.geometry.TriangleMesh()
    mesh.vertices = o3d.utility.Vector3dVector(np.ascontiguousarray(vertices, dtype=np.float64))
    mesh.triangles = o3d.utility.Vector3iVector(np.ascontiguousarray(triangles, dtype=np.int32))
    if not o3d.io.write_triangle_mesh(str(path), mesh, write_ascii=False):
        raise OSError(f"open3d could not write the mesh {path}")


def read_ply_cloud(path: Path) -> FloatArray:
    """Read the points (N, 3) of a PLY point cloud."""
    o3d = open3d()
    cloud = o3d.io.read_point_cloud(str(path))
    return np.asarray(cloud.points, dtype=np.float64).copy()
