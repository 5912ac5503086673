"""Reconstruction of a moving part (static vs moving) and opening-state estimation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.spatial import cKDTree

from articulation import Pose
from articulation.errors import DegenerateDataError, InvalidInputError
from mapping import (
    LinkBox,
    LinkSphere,
    ReconstructedPart,
    classify_static_moving,
    depth_to_points_world,
    estimate_opening,
    link_shape_filter,
    load_part,
    mesh_part,
    reconstruct_part,
    save_part,
)
from tests.mapping.synthetic import DEFAULT_FURNITURE, Box, kitchen, look_at, render

F = DEFAULT_FURNITURE
#: grasp frames at q = 0 of the drawer_1 handle (furniture frame) and the right door's
#: handle (hinge frame); x out of the front
X_F_DRAWER_GRIP = Pose((0.035, 0.85, 0.542))
X_HINGE_DOOR_GRIP = Pose((0.035, -0.54, 0.62))


def drawer_gripper(q: float) -> Pose:
    return F @ Pose((q, 0.0, 0.0)) @ X_F_DRAWER_GRIP


def door_gripper(q: float) -> Pose:
    return F @ Pose.from_xyz_rpy((0.0, 0.6, 0.0), (0.0, 0.0, q)) @ X_HINGE_DOOR_GRIP


@dataclass
class Recording:
    clouds: list[np.ndarray]
    grippers: list[Pose]
    shapes: list[list[LinkBox | LinkSphere]]
    truth_gripper: np.ndarray  # visible points of the true part, gripper frame
    part_label: str


def record(kind: str, qs: np.ndarray, eye, target, seed: int) -> Recording:
    """Clouds of a fixed camera while a gripper (with an arm) opens the part."""
    gen = np.random.default_rng(seed)
    clouds, grippers, shapes, truth = [], [], [], []
    label = "drawer_1" if kind == "drawer" else "door_right"
    for q in qs:
        if kind == "drawer":
            scene, Xg = kitchen(drawer_open=float(q)), drawer_gripper(float(q))
        else:
            scene, Xg = kitchen(door_angle=float(q)), door_gripper(float(q))
        arm = Box(Xg @ Pose((0.16, 0.0, 0.07)), np.array([0.12, 0.03, 0.03]), (40, 40, 40), "arm")
        wrist = Box(Xg @ Pose((0.05, 0.0, 0.0)), np.array([0.012, 0.03, 0.02]), (40, 40, 40), "arm")
        scene.boxes += [arm, wrist]
        f = render(scene, look_at(eye, target), rng=gen)
        clouds.append(depth_to_points_world(f.depth, f.K, f.X_world_camera))
        grippers.append(Xg)
        shapes.append([LinkBox(arm.X_world_box, arm.half), LinkSphere(Xg.position, 0.05)])
        ids = [i for i, b in enumerate(scene.boxes) if b.label == label]
        mask = np.isin(f.label, ids) & np.isfinite(f.depth)
        d = np.where(mask, f.depth, np.nan)
        truth.append(Xg.inverse().transform_points(depth_to_points_world(d, f.K, f.X_world_camera)))
    return Recording(clouds, grippers, shapes, np.concatenate(truth), label)


DRAWER_QS = np.linspace(0.0, 0.33, 12)
DOOR_QS = np.linspace(0.0, 1.3, 12)


@pytest.fixture(scope="module")
def drawer_recording() -> Recording:
    return record("drawer", DRAWER_QS, (1.35, -0.3, 1.45), (2.4, -0.85, 0.45), 51)


@pytest.fixture(scope="module")
def door_recording() -> Recording:
    return record("door", DOOR_QS, (1.2, 0.2, 1.4), (2.3, -0.3, 0.45), 52)


def precision_recall(rec: Recording, part: ReconstructedPart) -> tuple[float, float]:
    """Precision: part points within 1.5 cm of the true part's surface. Recall: true visible
    surface (1.5 cm voxels) within 2 cm of a reconstructed point."""
    truth_tree = cKDTree(rec.truth_gripper)
    d, _ = truth_tree.query(part.points_object, k=1)
    precision = float(np.mean(d < 0.015))
    from mapping import voxel_filter

    surface = voxel_filter(rec.truth_gripper, 0.015)
    d2, _ = cKDTree(part.points_object).query(surface, k=1)
    return precision, float(np.mean(d2 < 0.02))


@pytest.mark.parametrize(("kind", "min_recall"), [("drawer", 0.35), ("door", 0.85)])
def test_reconstruction_precision_and_recall(kind, min_recall, request) -> None:
    rec = request.getfixturevalue(f"{kind}_recording")
    result = reconstruct_part(rec.clouds, rec.grippers, self_filter=link_shape_filter(rec.shapes))
    precision, recall = precision_recall(rec, result.part)
    print(f"{kind}: precision {precision:.3f} recall {recall:.3f} points {result.part.point_count}")
    assert precision >= 0.95
    assert recall >= min_recall
    assert result.n_self > 0 and result.n_static > result.n_moving > 0


def test_without_the_self_filter_the_arm_moves_too(door_recording: Recording) -> None:
    rec = door_recording
    with_filter = reconstruct_part(
        rec.clouds, rec.grippers, self_filter=link_shape_filter(rec.shapes)
    )
    without = reconstruct_part(rec.clouds, rec.grippers)
    # the arm rides with the gripper, so it is "moving" unless filtered
    arm_region = np.array([0.16, 0.0, 0.07])

    def near_arm(part):
        return int(np.sum(np.linalg.norm(part.points_object - arm_region, axis=1) < 0.1))

    assert near_arm(without.part) > 20
    assert near_arm(with_filter.part) == 0


def test_part_bbox_checksum_and_files(door_recording: Recording, tmp_path) -> None:
    rec = door_recording
    part = reconstruct_part(
        rec.clouds, rec.grippers, self_filter=link_shape_filter(rec.shapes)
    ).part
    np.testing.assert_allclose(part.bbox_min, part.points_object.min(axis=0))
    assert part.point_count == len(part.points_object)
    again = ReconstructedPart.from_points(part.points_object)
    assert again.checksum == part.checksum and len(part.checksum) == 64
    files = save_part(part, tmp_path, "door_right")
    assert files.cloud_path.exists() and files.mesh_path.exists()
    assert len(files.cloud_sha256) == 64 and len(files.mesh_sha256) == 64
    loaded = load_part(files.cloud_path)
    np.testing.assert_allclose(loaded.points_object, part.points_object, atol=1e-9)
    vertices, triangles = mesh_part(part)
    assert len(triangles) > part.point_count // 2
    assert triangles.max() < len(vertices)
    with pytest.raises(InvalidInputError, match="file stem"):
        save_part(part, tmp_path, "../x")


def test_static_moving_classification_on_a_toy_scene(rng: np.random.Generator) -> None:
    wall = np.column_stack([np.zeros(400), rng.uniform(0, 1, 400), rng.uniform(0, 1, 400)])
    box = rng.uniform(-0.1, 0.1, (300, 3))
    clouds, grippers = [], []
    for k in range(4):
        X = Pose((0.5 + 0.1 * k, 0.5, 0.5))
        clouds.append(np.vstack([wall + rng.normal(0, 0.001, wall.shape), X.transform_points(box)]))
        grippers.append(X)
    labels = classify_static_moving(clouds, grippers, sigma_m=0.005)
    for lab in labels:
        assert np.mean(lab[:400] == 0) > 0.95
        assert np.mean(lab[400:] == 1) > 0.95
    with pytest.raises(InvalidInputError, match="K >= 2"):
        classify_static_moving(clouds[:1], grippers[:1])
    with pytest.raises(InvalidInputError, match="prior_ratio"):
        classify_static_moving(clouds, grippers, prior_ratio=0.5)
    with pytest.raises(DegenerateDataError, match="nothing to reconstruct"):
        reconstruct_part([wall, wall], [Pose.identity(), Pose((0.3, 0, 0))])


@pytest.fixture(scope="module")
def drawer_part(drawer_recording: Recording) -> ReconstructedPart:
    rec = drawer_recording
    return reconstruct_part(
        rec.clouds, rec.grippers, self_filter=link_shape_filter(rec.shapes)
    ).part


@pytest.fixture(scope="module")
def door_part(door_recording: Recording) -> ReconstructedPart:
    rec = door_recording
    return reconstruct_part(
        rec.clouds, rec.grippers, self_filter=link_shape_filter(rec.shapes)
    ).part


@pytest.mark.parametrize("q_true", [0.0, 0.137, 0.29])
def test_drawer_opening_from_one_cloud(drawer_part: ReconstructedPart, q_true: float) -> None:
    scene = kitchen(drawer_open=q_true)  # a person left it open; no robot in view
    f = render(scene, look_at((1.1, -0.5, 1.3), (2.4, -0.85, 0.45)), rng=np.random.default_rng(61))
    cloud = depth_to_points_world(f.depth, f.K, f.X_world_camera)
    est = estimate_opening(cloud, drawer_part, drawer_gripper, (0.0, 0.4))
    assert est.q == pytest.approx(q_true, abs=0.005)
    assert est.score > 0.5
    assert est.X_world_object.isclose(drawer_gripper(est.q))


@pytest.mark.parametrize("q_true", [0.3, 0.85])
def test_door_opening_from_one_cloud(door_part: ReconstructedPart, q_true: float) -> None:
    scene = kitchen(door_angle=q_true)
    f = render(scene, look_at((1.0, 0.0, 1.3), (2.3, -0.3, 0.45)), rng=np.random.default_rng(62))
    cloud = depth_to_points_world(f.depth, f.K, f.X_world_camera)
    est = estimate_opening(cloud, door_part, door_gripper, (0.0, 1.5))
    assert est.q == pytest.approx(q_true, abs=np.deg2rad(2.0))


def test_estimate_opening_validates(door_part: ReconstructedPart) -> None:
    with pytest.raises(InvalidInputError, match="q_range"):
        estimate_opening(np.zeros((5, 3)), door_part, door_gripper, (1.0, 0.0))
