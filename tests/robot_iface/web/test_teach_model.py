"""The taught model from a front's shape, a handle click and the chosen model (no simulator)."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import Pose, RevoluteModel
from articulation.errors import InvalidInputError
from knowledge import ModelRecord, RevoluteParameters, SemanticMap
from robot_iface.service._web import png_bytes, project_points, select_candidate
from robot_iface.skills._teach import (
    DOOR_ANGLE_RAD,
    learned_from_motion,
    taught_model,
    taught_object,
    teach_records,
)

# a front facing -y (as in the seed kitchens): x = (0, -1, 0), y = (1, 0, 0), z = up
X_FRONT = Pose.from_matrix(
    np.array([[0.0, 1.0, 0.0, 1.0], [-1.0, 0.0, 0.0, 2.8], [0.0, 0.0, 1.0, 0.5], [0, 0, 0, 1]])
)
W, H = 0.6, 0.7


def _handle(y: float, z: float, standoff: float = 0.04) -> np.ndarray:
    return X_FRONT.transform_points(np.array([[standoff, y, z]]))[0]


def test_drawer_pulls_out_along_the_normal() -> None:
    p = _handle(0.0, 0.25)
    model, (lo, hi) = taught_model(X_FRONT, W, H, p, "drawer")
    assert model.kind == "prismatic"
    np.testing.assert_allclose(model.forward(0.0).position, p, atol=1e-9)
    np.testing.assert_allclose(
        model.forward(0.3).position, p + np.array([0.0, -0.3, 0.0]), atol=1e-9
    )
    assert (lo, hi) == (0.0, 0.4)


@pytest.mark.parametrize(
    ("choice", "handle_yz", "hinge_x"),
    [("left_hinge", (0.24, 0.1), 0.7), ("right_hinge", (-0.24, 0.1), 1.3)],
)
def test_side_hinges_swing_the_handle_out(
    choice: str, handle_yz: tuple[float, float], hinge_x: float
) -> None:
    p = _handle(*handle_yz)
    model, (_, hi) = taught_model(X_FRONT, W, H, p, choice)
    assert model.kind == "revolute"
    np.testing.assert_allclose(model.forward(0.0).position, p, atol=1e-9)
    # the axis is the vertical front edge on the hinge side, level with the handle
    assert model.axis_point[0] == pytest.approx(hinge_x)  # type: ignore[attr-defined]
    assert abs(model.axis_direction[2]) == pytest.approx(1.0)  # type: ignore[attr-defined]
    # opening moves the handle out of the front (towards -y here), keeping its height
    q = 0.5
    moved = model.forward(q).position
    assert moved[1] < p[1] - 0.1
    assert moved[2] == pytest.approx(p[2])
    assert hi == pytest.approx(DOOR_ANGLE_RAD)


def test_bottom_hinge_tilts_the_top_out() -> None:
    p = _handle(0.0, 0.3)
    model, _ = taught_model(X_FRONT, W, H, p, "bottom_hinge")
    moved = model.forward(0.6).position
    assert moved[1] < p[1] - 0.1  # out of the front
    assert moved[2] < p[2] - 0.05  # and down
    assert moved[0] == pytest.approx(p[0])


def test_bad_teaching_input_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="one of"):
        taught_model(X_FRONT, W, H, _handle(0, 0), "sliding")
    with pytest.raises(InvalidInputError, match="on the front"):
        taught_model(X_FRONT, W, H, _handle(0.6, 0.0), "drawer")
    with pytest.raises(InvalidInputError, match="from the left hinge"):
        taught_model(X_FRONT, W, H, _handle(-0.29, 0.0, 0.0), "left_hinge")


def test_taught_records_store_with_source_taught() -> None:
    p = _handle(0.24, 0.1)
    taught = taught_object(X_FRONT, W, H, p, "left_hinge")
    iri = "https://example.org/taught/door1"
    smap = SemanticMap.open("memory:")
    smap.put(*teach_records(taught, iri, kitchen="https://example.org/k"), robot=None)
    model = smap.current_model(iri)
    assert model is not None and model.source == "taught" and model.kind == "revolute"
    feats = smap.door_features(iri)
    assert feats is not None
    assert feats.handle_offset_y == pytest.approx(0.24)
    assert feats.door_width == pytest.approx(W)
    assert smap.get_object(iri).kind == "cabinet_door"
    # the handle runs vertically on a side-hinged door (y along the bar = up)
    pose = smap.handle_of(iri).pose
    assert pose is not None
    np.testing.assert_allclose(pose.rotation_matrix()[:, 1], [0, 0, 1], atol=1e-9)


class _Cand:
    def __init__(self, corners: list[list[float]]) -> None:
        self.corners_px = np.array(corners)


def test_two_diagonal_clicks_select_a_candidate() -> None:
    a = _Cand([[100, 300], [300, 300], [300, 100], [100, 100]])
    b = _Cand([[400, 300], [500, 300], [500, 200], [400, 200]])
    assert select_candidate([a, b], (305, 95), (98, 302))[0] == 0
    assert select_candidate([a, b], (400, 200), (500, 300))[0] == 1  # the other diagonal
    from robot_iface.service._sparql import ServiceError

    with pytest.raises(ServiceError, match="not the diagonal"):
        select_candidate([a, b], (200, 200), (250, 250))


def test_png_and_projection() -> None:
    img = np.zeros((4, 5, 3), dtype=np.uint8)
    img[1, 2] = (255, 10, 20)
    data = png_bytes(img)
    assert data.startswith(b"\x89PNG") and b"IHDR" in data and data.endswith(b"IEND\xaeB`\x82")
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    px = project_points(np.array([[0.1, 0.0, 1.0], [0, 0, -1.0]]), K, Pose(np.zeros(3)))
    np.testing.assert_allclose(px[0], [370, 240])
    assert np.isnan(px[1]).all()


def _taught_record(choice: str, p: np.ndarray) -> ModelRecord:
    taught = taught_object(X_FRONT, W, H, p, choice)
    records = teach_records(
        taught, "http://example.org/taught/x", kitchen="http://example.org/kitchen"
    )
    (rec,) = [r for r in records if isinstance(r, ModelRecord)]
    return rec


def test_motion_observed_along_a_taught_door_replaces_it_by_the_learned_model() -> None:
    # taught: a right hinge at the front's edge; the true hinge sits 3 cm further in
    p = _handle(-0.24, 0.1)
    rec = _taught_record("right_hinge", p)
    true = RevoluteModel(
        np.array([1.33, 2.8, 0.6]), np.array([0.0, 0.0, 1.0]), 0.0, has_orientation=False
    )
    radial = p - true.axis_point
    radial[2] = 0.0
    true = RevoluteModel(
        np.array([1.33, 2.8, p[2]]),
        np.array([0.0, 0.0, 1.0]),
        float(np.linalg.norm(radial)),
        reference_direction=radial / np.linalg.norm(radial),
        has_orientation=False,
    )
    rng = np.random.default_rng(4)
    q = np.linspace(0.0, 1.0, 200) * (1 if true.forward(0.3).position[1] < p[1] else -1)
    pts = true.forward_many(q)[:, :3] + rng.normal(0.0, 0.003, (200, 3))
    learned, why = learned_from_motion(pts, rec)
    assert learned is not None, why
    assert learned.source == "learned" and learned.kind == "revolute"
    assert learned.object == rec.object and learned.iri != rec.iri
    assert isinstance(learned.parameters, RevoluteParameters)
    assert learned.parameters.radius == pytest.approx(true.radius, abs=0.01)
    # canonical: q = 0 where the motion started, the taught extent kept
    assert learned.range == pytest.approx((0.0, DOOR_ANGLE_RAD))
    assert learned.quality is not None and learned.quality.posterior > 0.9
    assert "replaces the taught one" in why
    # written after the taught model, it becomes the current one
    smap = SemanticMap.open("memory:")
    smap.put(
        *teach_records(
            taught_object(X_FRONT, W, H, p, "right_hinge"),
            rec.object,
            kitchen="http://example.org/kitchen",
        )
    )
    smap.put(learned)
    current = smap.current_model(rec.object)
    assert current is not None and current.iri == learned.iri


def test_too_little_motion_or_another_kind_keeps_the_taught_model() -> None:
    p = _handle(0.0, 0.25)
    rec = _taught_record("drawer", p)
    rng = np.random.default_rng(5)
    still = p + rng.normal(0.0, 0.002, (50, 3))
    learned, why = learned_from_motion(still, rec)
    assert learned is None and "cm" in why
    door = RevoluteModel(
        p + np.array([0.3, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.3,
        reference_direction=np.array([-1.0, 0.0, 0.0]),
        has_orientation=False,
    )
    arc = door.forward_many(np.linspace(0.0, 1.2, 150))[:, :3] + rng.normal(0.0, 0.002, (150, 3))
    learned, why = learned_from_motion(arc, rec)
    assert learned is None and "revolute" in why and "taught prismatic" in why
    learned, why = learned_from_motion(np.zeros((3, 3)), rec)
    assert learned is None and "too few" in why
