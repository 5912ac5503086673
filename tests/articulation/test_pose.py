"""Pose algebra: composition, inverse, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from articulation import Pose, rotation_angle
from articulation.errors import InvalidInputError
from tests.strategies import poses


@given(X=poses())
@settings(deadline=None)  # no timing in unit tests (a shared machine is slow)
def test_pose_times_inverse_is_identity(X: Pose) -> None:
    assert (X @ X.inverse()).isclose(Pose.identity(), atol_m=1e-9, atol_rad=1e-6)


@given(X=poses(), Y=poses())
@settings(deadline=None)  # no timing in unit tests (a shared machine is slow)
def test_compose_matches_matrix_product(X: Pose, Y: Pose) -> None:
    np.testing.assert_allclose((X @ Y).matrix(), X.matrix() @ Y.matrix(), atol=1e-9)


@given(X=poses())
@settings(deadline=None)  # no timing in unit tests (a shared machine is slow)
def test_matrix_round_trip(X: Pose) -> None:
    assert Pose.from_matrix(X.matrix()).isclose(X, atol_m=1e-12, atol_rad=1e-6)


def test_transform_points_frames_cancel() -> None:
    X_world_door = Pose.from_xyz_rpy((1.0, 2.0, 0.0), (0.0, 0.0, np.pi / 2))
    points_door = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.5]])
    points_world = X_world_door.transform_points(points_door)
    np.testing.assert_allclose(points_world, [[1.0, 3.0, 0.0], [0.0, 2.0, 0.5]], atol=1e-12)


def test_quaternion_renormalised_within_tolerance() -> None:
    X = Pose((0, 0, 0), (0, 0, 0, 1.0005))
    assert np.linalg.norm(X.quaternion) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize(
    ("position", "quaternion", "message"),
    [
        ((0, 0, np.nan), (0, 0, 0, 1), "finite"),
        ((0, 0), (0, 0, 0, 1), "shape"),
        ((0, 0, 0), (0, 0, 0, 2), "unit norm"),
        ((0, 0, 0), (0, 0, 0, 0), "unit norm"),
    ],
)
def test_bad_pose_is_a_clear_error(
    position: tuple[float, ...], quaternion: tuple[float, ...], message: str
) -> None:
    with pytest.raises(InvalidInputError, match=message):
        Pose(np.array(position, dtype=float), np.array(quaternion, dtype=float))


def test_pose_arrays_are_read_only() -> None:
    X = Pose((1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="read-only"):
        X.position[0] = 5.0


@given(angle=st.floats(0.0, np.pi - 1e-6))
@settings(deadline=None)  # no timing in unit tests (a shared machine is slow)
def test_rotation_angle_is_shortest(angle: float) -> None:
    a = Pose.from_xyz_rpy((0, 0, 0), (0, 0, 0)).quaternion
    b = Pose.from_xyz_rpy((0, 0, 0), (0, 0, angle)).quaternion
    assert rotation_angle(a, b) == pytest.approx(angle, abs=1e-6)
    assert rotation_angle(a, -b) == pytest.approx(angle, abs=1e-6)
