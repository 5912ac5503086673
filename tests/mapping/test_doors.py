"""Door candidates (Manhattan), door features, recall by the seed similarity, clicks."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import Pose
from articulation.errors import InvalidInputError, NotFoundError
from mapping import (
    DoorCandidate,
    DoorFeatures,
    bilateral_filter_depth,
    detect_door_candidates,
    door_features,
    door_similarity,
    pixel_to_point,
    recall,
)
from tests.mapping.synthetic import Frame, K, Scene, kitchen, look_at, render

TARGET = (2.4, -0.25, 0.5)


def _frame(scene: Scene, eye, seed: int, target=TARGET) -> Frame:
    return render(scene, look_at(eye, target), rng=np.random.default_rng(seed))


def _pixel(frame: Frame, point_world: np.ndarray) -> tuple[float, float]:
    cam = frame.X_world_camera.inverse().transform_points(point_world[None])[0]
    return (
        float(K[0, 0] * cam[0] / cam[2] + K[0, 2]),
        float(K[1, 1] * cam[1] / cam[2] + K[1, 2]),
    )


def _matches(
    scene: Scene, cands: list[DoorCandidate], tol_m: float = 0.025
) -> dict[str, DoorCandidate]:
    out = {}
    for d in scene.doors:
        for c in cands:
            if (
                np.linalg.norm(c.X_world_door.position - d.X_world_door.position) < tol_m
                and abs(c.width_m - d.width_m) < tol_m
                and abs(c.height_m - d.height_m) < tol_m
            ):
                out[d.name] = c
                break
    return out


def test_every_closed_front_is_a_candidate() -> None:
    scene = kitchen()
    cands = detect_door_candidates(*_args(_frame(scene, (1.0, -0.2, 1.3), 31)))
    found = _matches(scene, cands)
    assert sorted(found) == sorted(d.name for d in scene.doors)
    for name, c in found.items():
        truth = next(d for d in scene.doors if d.name == name)
        # the door frame's x axis is the front normal, towards the camera
        assert (
            c.X_world_door.rotation_matrix()[:, 0] @ truth.X_world_door.rotation_matrix()[:, 0]
            > 0.999
        )
        assert c.contains(truth.X_world_door.position)


def _args(f: Frame):
    return f.depth, f.rgb, f.K, f.X_world_camera


def test_half_open_door_and_drawer_are_candidates() -> None:
    scene = kitchen(door_angle=0.6, drawer_open=0.2)
    cands = detect_door_candidates(*_args(_frame(scene, (1.0, 0.1, 1.3), 32)))
    found = _matches(scene, cands, tol_m=0.03)
    assert {"door_right", "drawer_1", "door_left"} <= set(found)
    leaf = found["door_right"]
    # the leaf's normal is turned by the opening angle about the vertical
    yaw = np.arccos(leaf.X_world_door.rotation_matrix()[:, 0] @ [-1.0, 0.0, 0.0])
    assert yaw == pytest.approx(0.6, abs=np.deg2rad(3))


def test_candidates_corners_project_into_the_image() -> None:
    f = _frame(kitchen(), (1.0, -0.2, 1.3), 33)
    for c in detect_door_candidates(*_args(f)):
        for corner, px in zip(c.corners_world, c.corners_px, strict=True):
            np.testing.assert_allclose(_pixel(f, corner), px, atol=1e-6)


def test_similarity_formula() -> None:
    a = DoorFeatures(0.75, 0.6, 0.48, 0.24, 0.14)
    assert door_similarity(a, a) == pytest.approx(0.25)
    b = DoorFeatures(0.75, 0.6, 0.48, 0.24 - 0.03, 0.14 + 0.04)  # handle 5 cm off
    assert door_similarity(a, b) == pytest.approx(0.5 * 0.45)
    far = DoorFeatures(2.0, 0.9, 1.0, -0.4, 0.0)
    assert door_similarity(a, far) == pytest.approx(0.1 * 0.1)
    with pytest.raises(InvalidInputError, match="door_height"):
        DoorFeatures(0.0, 0.6, 0.48, 0.0, 0.0)


def _teach(scene: Scene, f: Frame) -> dict[str, DoorFeatures]:
    """What a teacher does: pick each door's candidate and click its handle."""
    cands = detect_door_candidates(*_args(f))
    found = _matches(scene, cands)
    taught = {}
    for d in scene.doors:
        handle = next(h for h in scene.handles if h.name == d.handle)
        u, v = _pixel(f, handle.position_world)
        point = pixel_to_point(u, v, f.depth, f.K, f.X_world_camera, found[d.name].plane)
        taught[d.name] = door_features(found[d.name], point)
    return taught


@pytest.fixture(scope="module")
def taught() -> dict[str, DoorFeatures]:
    scene = kitchen()
    return _teach(scene, _frame(scene, (1.0, -0.2, 1.3), 34))


def _click_recall(scene: Scene, f: Frame, name: str, stored: dict[str, DoorFeatures]):
    handle = next(h for h in scene.handles if h.name == name)
    u, v = _pixel(f, handle.position_world)
    cands = detect_door_candidates(*_args(f))
    plane = next(c.plane for c in cands if c.contains(handle.position_world))
    point = pixel_to_point(u, v, f.depth, f.K, f.X_world_camera, plane)
    return recall(cands, point, stored)


def test_taught_features_match_the_truth(taught: dict[str, DoorFeatures]) -> None:
    left = taught["door_left"]
    assert left.door_height == pytest.approx(0.756, abs=0.02)
    assert left.door_width == pytest.approx(0.596, abs=0.02)
    assert left.centre_height == pytest.approx(0.48, abs=0.02)
    # the handle sits 0.24 m right of the left door's centre (as seen from the front)
    assert left.handle_offset_y == pytest.approx(0.24, abs=0.02)
    assert left.handle_offset_z == pytest.approx(0.14, abs=0.02)


@pytest.mark.parametrize("name", ["door_left", "drawer_1"])
def test_recall_from_a_viewpoint_30_cm_to_the_side(taught, name: str) -> None:
    scene = kitchen()
    f = _frame(scene, (1.0, 0.1, 1.3), 35)
    result = _click_recall(scene, f, name, taught)
    assert result.door_id == name
    assert result.similarity >= 0.2  # the default threshold


def test_recall_after_moving_and_turning_the_furniture(taught) -> None:
    moved = Pose.from_xyz_rpy((2.15, 0.3, 0.0), (0.0, 0.0, np.pi + 0.17))
    scene = kitchen(X_world_furniture=moved)
    f = _frame(scene, (0.8, 0.05, 1.35), 36, target=(2.2, 0.05, 0.5))
    for name in ("door_left", "drawer_2"):
        result = _click_recall(scene, f, name, taught)
        assert result.door_id == name


def test_recall_of_a_different_door_fails_below_threshold(taught) -> None:
    scene = kitchen()
    f = _frame(scene, (1.0, 0.1, 1.3), 37)
    only_drawers = {k: v for k, v in taught.items() if k.startswith("drawer")}
    with pytest.raises(NotFoundError, match="threshold"):
        _click_recall(scene, f, "door_left", only_drawers)
    # the two lower drawers look alike but sit at different heights: not confused
    result = _click_recall(scene, f, "drawer_0", only_drawers)
    assert result.door_id == "drawer_0"


def test_recall_needs_a_candidate_around_the_click(taught) -> None:
    with pytest.raises(NotFoundError, match="contains the clicked point"):
        recall([], np.array([2.4, 0.0, 0.5]), taught)
    with pytest.raises(NotFoundError, match="no stored doors"):
        recall([], np.array([2.4, 0.0, 0.5]), {})


def test_click_without_depth_uses_the_plane_behind() -> None:
    scene = kitchen(specular=True)
    f = _frame(scene, (1.0, -0.2, 1.3), 38)
    handle = next(h for h in scene.handles if h.name == "door_left")
    u, v = _pixel(f, handle.position_world)
    assert np.isnan(f.depth[round(v), round(u)])
    cands = detect_door_candidates(*_args(f))
    door = next(c for c in cands if c.contains(handle.position_world))
    point = pixel_to_point(u, v, f.depth, f.K, f.X_world_camera, door.plane)
    assert door.plane.signed_distance(point[None])[0] == pytest.approx(0.0, abs=1e-9)
    assert np.linalg.norm(point[1:] - handle.position_world[1:]) < 0.03
    with pytest.raises(NotFoundError, match="no depth"):
        pixel_to_point(u, v, f.depth, f.K, f.X_world_camera)
    with pytest.raises(InvalidInputError, match="inside"):
        pixel_to_point(700, 10, f.depth, f.K, f.X_world_camera)
    # a pixel with depth gives its own 3D point
    p = pixel_to_point(320, 400, f.depth, f.K, f.X_world_camera)
    assert p[2] == pytest.approx(0.0, abs=0.01)  # the floor


def test_bilateral_filter_keeps_edges_and_holes() -> None:
    depth = np.full((20, 20), 2.0)
    depth[:, 10:] = 1.0
    depth[5, 5] = np.nan
    out = bilateral_filter_depth(depth)
    assert np.isnan(out[5, 5])
    np.testing.assert_allclose(out[:, :9][np.isfinite(out[:, :9])], 2.0, atol=1e-6)
    np.testing.assert_allclose(out[:, 11:], 1.0, atol=1e-6)
