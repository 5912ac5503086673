"""Trajectory readers and error metrics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from articulation import (
    PrismaticModel,
    RevoluteModel,
    axis_angle_error,
    load_trajectory,
    reprojection_error,
    size_error,
    validate_trajectory,
)
from articulation.errors import InvalidInputError
from tests.articulation._synth import DOOR, DRAWER, HANDLE


def test_whitespace_logs_3_7_9_columns(tmp_path: Path) -> None:
    (tmp_path / "a.log").write_text("# comment\n0 0 0\n 1.5 2 3e-1\n\n")
    np.testing.assert_allclose(load_trajectory(tmp_path / "a.log"), [[0, 0, 0], [1.5, 2, 0.3]])
    (tmp_path / "b.log").write_text("1 2 3 0 0 0 1\n1 2 3 0 0 1 0\n")
    assert load_trajectory(tmp_path / "b.log").shape == (2, 7)
    (tmp_path / "c.txt").write_text("1 2 3 0 0 0 1 0.5 0.6\n")
    np.testing.assert_allclose(load_trajectory(tmp_path / "c.txt"), [[1, 2, 3, 0, 0, 0, 1]])


def test_csv_with_header_and_time(tmp_path: Path) -> None:
    (tmp_path / "a.csv").write_text(
        "t,x,y,z,qx,qy,qz,qw\n0.0,1,2,3,0,0,0,1.0004\n0.1,1,2,4,0,0,0,1\n"
    )
    traj = load_trajectory(tmp_path / "a.csv")
    assert traj.shape == (2, 7)
    assert np.linalg.norm(traj[0, 3:]) == pytest.approx(1.0)  # renormalised within 1e-3
    (tmp_path / "b.csv").write_text("x, y, z\n1,2,3\n")
    assert load_trajectory(tmp_path / "b.csv").shape == (1, 3)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "no poses"),
        ("1 2\n", "3, 7 or 9 columns"),
        ("1 2 3\n1 2 3 4\n", "like the first line"),
        ("1 2 x\n", "not a number"),
        ("1 2 3 0 0 0 2\n", "unit norm"),
        ("1 2 nan\n", "finite"),
        ("a,b,c\n1,2,3\n", "header"),
        ("x,y,z\n1,2\n", "comma-separated"),
        ("x,y,z\n", "no poses"),
    ],
)
def test_bad_files_are_clear_errors(text: str, match: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(InvalidInputError, match=match):
        load_trajectory(path)


def test_missing_file_is_oserror(tmp_path: Path) -> None:
    with pytest.raises(OSError):
        load_trajectory(tmp_path / "missing.log")


def test_validate_returns_a_copy() -> None:
    raw = np.array([[0.0, 0, 0, 0, 0, 0, 1.0005]])
    out = validate_trajectory(raw)
    assert raw[0, 6] == 1.0005
    assert out[0, 6] == pytest.approx(1.0)


def test_reprojection_error_of_exact_poses_is_zero() -> None:
    for model in (HANDLE, DRAWER, DOOR):
        pos, rot = reprojection_error(model, model.sample(0.0, 0.5, 0.05))
        assert pos < 1e-9
        assert rot < 1e-6


def test_reprojection_error_measures_offsets() -> None:
    traj = DRAWER.sample(0.0, 0.3, 0.01)
    normal = np.cross(DRAWER.direction, [0, 0, 1.0])
    traj[:, :3] += 0.01 * normal / np.linalg.norm(normal)
    pos, _ = reprojection_error(DRAWER, traj)
    assert pos == pytest.approx(0.01, rel=1e-6)


def test_size_and_axis_errors() -> None:
    bigger = RevoluteModel(DOOR.axis_point, DOOR.axis_direction, DOOR.radius * 1.1)
    assert size_error(bigger, DOOR) == pytest.approx(0.1)
    tilted = RevoluteModel(DOOR.axis_point, (0.0, math.sin(0.1), math.cos(0.1)), DOOR.radius)
    assert axis_angle_error(tilted, DOOR) == pytest.approx(0.1)
    flipped = PrismaticModel(DRAWER.origin, -DRAWER.direction)
    assert axis_angle_error(flipped, DRAWER) == pytest.approx(0.0, abs=1e-7)
    assert size_error(DRAWER, DRAWER, stroke=0.38, true_stroke=0.4) == pytest.approx(-0.05)
    with pytest.raises(InvalidInputError, match="same kind"):
        size_error(DRAWER, DOOR)
    with pytest.raises(InvalidInputError, match="stroke"):
        size_error(DRAWER, DRAWER)
    with pytest.raises(InvalidInputError, match="rigid"):
        axis_angle_error(HANDLE, HANDLE)
