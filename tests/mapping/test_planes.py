"""Depth -> clouds, voxel filter, plane segmentation and classification."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from articulation import Pose
from articulation.errors import InvalidInputError
from mapping import (
    FrontPlane,
    ScenePlane,
    depth_to_points_camera,
    depth_to_points_world,
    estimate_normals,
    fuse_frames,
    voxel_filter,
)
from tests.mapping.conftest import Scan
from tests.mapping.synthetic import K


def test_back_projection_inverts_the_pinhole_model(rng: np.random.Generator) -> None:
    depth = rng.uniform(0.6, 3.0, (48, 64)).astype(np.float32)
    depth[5, 7] = np.nan
    points, pixels = depth_to_points_camera(depth, K)
    assert len(points) == 48 * 64 - 1
    uv = points[:, :2] / points[:, 2:] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    np.testing.assert_allclose(uv, pixels[:, ::-1], atol=1e-6)
    np.testing.assert_allclose(points[:, 2], depth[pixels[:, 0], pixels[:, 1]], rtol=1e-6)


def test_world_points_use_the_camera_pose() -> None:
    depth = np.full((4, 4), 2.0, dtype=np.float32)
    X = Pose.from_xyz_rpy((1.0, 2.0, 3.0), (0.3, -0.2, 1.0))
    world = depth_to_points_world(depth, K, X)
    cam, _ = depth_to_points_camera(depth, K)
    np.testing.assert_allclose(world, X.transform_points(cam), atol=1e-12)


@pytest.mark.parametrize(
    "depth",
    [np.zeros((4,), np.float32), np.ones((4, 4), np.int32), np.full((4, 4), np.inf, np.float32)],
)
def test_bad_depth_is_rejected(depth: np.ndarray) -> None:
    with pytest.raises(InvalidInputError, match="depth"):
        depth_to_points_camera(depth, K)


def test_voxel_filter_averages_each_voxel() -> None:
    pts = np.array([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [0.5, 0.5, 0.5]])
    out = voxel_filter(pts, 0.1)
    np.testing.assert_allclose(out, [[0.02, 0.02, 0.02], [0.5, 0.5, 0.5]])
    with pytest.raises(InvalidInputError, match="voxel_size_m"):
        voxel_filter(pts, 0.0)
    with pytest.raises(InvalidInputError, match=r"\(N, 3\)"):
        voxel_filter(np.zeros((3, 2)), 0.1)


def test_fuse_frames_needs_a_frame() -> None:
    with pytest.raises(InvalidInputError, match="at least one"):
        fuse_frames([])


def test_normals_face_the_viewpoint(rng: np.random.Generator) -> None:
    pts = np.column_stack([rng.uniform(-1, 1, 500), rng.uniform(-1, 1, 500), np.zeros(500)])
    normals = estimate_normals(pts, radius_m=0.2, viewpoint=[0.0, 0.0, -2.0])
    assert np.all(normals[:, 2] < -0.99)


def test_room_planes_are_classified(kitchen_scan: Scan) -> None:
    layout = kitchen_scan.layout
    assert layout.floor is not None and layout.ceiling is not None
    assert layout.floor.offset == pytest.approx(0.0, abs=0.01)
    assert -layout.ceiling.offset == pytest.approx(2.6, abs=0.02)
    assert len(layout.walls) == 1
    wall = layout.walls[0]
    assert wall.normal @ [-1.0, 0.0, 0.0] > 0.999 and -wall.offset == pytest.approx(3.0, abs=0.01)
    assert len(layout.fronts) == 1
    front = layout.fronts[0]
    assert isinstance(front, FrontPlane) and front.kind == "front"
    assert front.X_world_plane.position[0] == pytest.approx(2.4, abs=0.01)
    # the unit spans world y in [-1.1, 0.6], z in [0.1, 0.86]
    np.testing.assert_allclose(front.extent, [1.696, 0.756], atol=0.05)
    np.testing.assert_allclose(front.X_world_plane.position[1:], [-0.25, 0.48], atol=0.03)
    assert [s.offset for s in layout.surfaces] == [pytest.approx(0.9, abs=0.01)]


def test_front_polygon_contains_its_inside(kitchen_scan: Scan) -> None:
    front = kitchen_scan.layout.fronts[0]
    inside = np.array([[2.4, -0.25, 0.48], [2.3, 0.5, 0.2]])
    outside = np.array([[2.4, 0.8, 0.48], [2.4, -0.25, 1.2]])
    assert front.contains(inside).all()
    assert not front.contains(outside).any()
    assert front.signed_distance(np.array([[2.3, 0.0, 0.5]]))[0] == pytest.approx(0.1, abs=0.01)
    d = front.to_plane(inside)
    np.testing.assert_allclose(front.from_plane(d), inside, atol=1e-12)


def test_scene_plane_rejects_a_non_unit_normal(kitchen_scan: Scan) -> None:
    p = kitchen_scan.layout.fronts[0]
    with pytest.raises(InvalidInputError, match="unit vector"):
        ScenePlane(
            "front",
            p.normal * 2,
            p.offset,
            p.polygon_world,
            p.extent,
            1,
            p.X_world_plane,
            p.polygon_plane,
        )


def test_mapping_imports_no_forbidden_module() -> None:
    code = (
        "import sys, mapping; "
        "bad = [m for m in ('open3d', 'pybullet', 'rdflib', 'zenoh', 'rerun', 'knowledge', "
        "'robot_iface') if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_only_the_o3d_module_imports_open3d() -> None:
    from pathlib import Path

    import mapping

    root = Path(mapping.__file__).parent
    importers = sorted(
        p.name for p in root.glob("*.py") if "import open3d" in p.read_text(encoding="utf-8")
    )
    assert importers == ["_o3d.py"]


def test_scan_layout_fuses_segments_and_classifies(kitchen_scan: Scan) -> None:
    from mapping import scan_layout

    frames = [(f.depth, f.K, f.X_world_camera) for f in kitchen_scan.frames]
    layout = scan_layout(frames, rng=np.random.default_rng(7))
    assert layout.floor is not None and len(layout.walls) == 1 and len(layout.fronts) == 1
    np.testing.assert_allclose(
        layout.fronts[0].extent, kitchen_scan.layout.fronts[0].extent, atol=0.03
    )


def _face(rng: np.random.Generator, y: float, x: tuple[float, float], z: tuple[float, float]):
    """Points of a vertical face {y = const} facing -y on a 2 cm grid, 2 mm noise."""
    xs, zs = np.meshgrid(np.arange(*x, 0.02), np.arange(*z, 0.02))
    pts = np.column_stack([xs.ravel(), np.full(xs.size, y), zs.ravel()])
    return pts + rng.normal(0.0, 0.002, pts.shape)


def test_a_patch_refits_the_plane_ransac_spanned_over_two_surfaces(
    rng: np.random.Generator,
) -> None:
    from mapping._planes import _refit_patch

    # an upper cabinet's front (y = 3.65, z 1.9-2.4) on the plane RANSAC put through it and
    # a plinth 0.23 m nearer and 2 m lower: tilted 5.5 degrees
    cabinet = _face(rng, 3.65, (2.2, 3.3), (1.9, 2.4))
    tilt = np.deg2rad(5.5)
    n_bad = np.array([0.0, -np.cos(tilt), np.sin(tilt)])
    off_bad = float(np.array([2.7, 3.42, 0.04]) @ n_bad)  # through the plinth
    n, off = _refit_patch(cabinet, n_bad, off_bad)
    assert float(n @ np.array([0.0, -1.0, 0.0])) > np.cos(np.deg2rad(0.5))
    assert abs(float(cabinet.mean(axis=0) @ n) - off) < 1e-9
    assert abs(off + 3.65) < 0.003
    # a thin strip (the plinth: 8 cm tall) keeps the plane it was found on
    plinth = _face(rng, 3.43, (1.0, 3.8), (0.0, 0.08))
    assert _refit_patch(plinth, n_bad, off_bad) == (n_bad, off_bad)
    # a patch already on its plane (turned by less than 2 degrees) keeps it exactly
    n_ok = np.array([0.0, -np.cos(0.01), np.sin(0.01)])
    same = _refit_patch(cabinet, n_ok, float(cabinet.mean(axis=0) @ n_ok))
    assert same[0] is n_ok


def test_bands_of_one_surface_on_two_planes_merge(rng: np.random.Generator) -> None:
    from mapping._planes import _fit_plane, _merge_coplanar

    # a face seen steeply from below came out as two bands on planes tilted a few degrees
    low = _face(rng, 3.65, (2.2, 3.3), (1.9, 2.15))
    high = _face(rng, 3.65, (2.2, 3.3), (2.16, 2.4))

    def tilted(points: np.ndarray, deg: float) -> tuple[np.ndarray, float, np.ndarray]:
        t = np.deg2rad(deg)
        n = np.array([0.0, -np.cos(t), np.sin(t)])
        return n, float(points.mean(axis=0) @ n), points

    away = _face(rng, 3.45, (2.2, 3.3), (2.4, 2.6))  # 20 cm nearer: another surface
    apart = _face(rng, 3.65, (0.2, 1.0), (1.9, 2.4))  # coplanar, 1.2 m to the side
    out = _merge_coplanar(
        [tilted(low, 4.0), tilted(high, -1.5), tilted(away, 0.0), tilted(apart, 0.0)],
        offset_m=0.05,
        gap_m=0.04,
    )
    assert len(out) == 3
    merged = max(out, key=lambda g: len(g[2]))
    assert len(merged[2]) == len(low) + len(high)
    n, _ = _fit_plane(np.vstack([low, high]))
    assert float(abs(merged[0] @ n)) > 1 - 1e-9
    assert float(merged[0] @ np.array([0.0, -1.0, 0.0])) > np.cos(np.deg2rad(0.5))
    # the two bands stay apart when they do not touch
    gap = _face(rng, 3.65, (2.2, 3.3), (2.25, 2.4))
    assert (
        len(_merge_coplanar([tilted(low, 4.0), tilted(gap, -1.5)], offset_m=0.05, gap_m=0.04)) == 2
    )
