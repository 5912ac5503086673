"""Splitting a counter run's front plane into the individual fronts along their seams."""

from __future__ import annotations

import numpy as np
import pytest

from articulation.errors import InvalidInputError
from mapping import (
    FrontPlane,
    classify_planes,
    fuse_frames,
    segment_planes,
    split_front,
    split_fronts,
)
from tests.mapping.conftest import SCAN_EYE, Scan
from tests.mapping.synthetic import Scene, render, room, scan_poses


def _frames(scan: Scan, *, colour: bool = True) -> list[tuple]:
    return [(f.depth, f.rgb if colour else None, f.K, f.X_world_camera) for f in scan.frames]


def _match(fronts: tuple[FrontPlane, ...] | list[FrontPlane], centre: np.ndarray) -> FrontPlane:
    return min(fronts, key=lambda p: float(np.linalg.norm(p.X_world_plane.position - centre)))


def test_the_kitchen_unit_splits_into_its_five_fronts(kitchen_scan: Scan) -> None:
    # one coplanar run: two doors and a column of three drawers, 4 mm gaps between them
    assert len(kitchen_scan.layout.fronts) == 1
    layout = split_fronts(kitchen_scan.layout, _frames(kitchen_scan))
    truth = kitchen_scan.scene.doors
    assert len(layout.fronts) == len(truth) == 5
    for door in truth:
        best = _match(layout.fronts, door.X_world_door.position)
        err = float(np.linalg.norm(best.X_world_plane.position - door.X_world_door.position))
        print(door.name, round(err, 3), np.round(best.extent, 3), (door.width_m, door.height_m))
        assert err <= 0.03, door.name
        assert abs(best.extent[0] - door.width_m) <= 0.04, door.name
        assert abs(best.extent[1] - door.height_m) <= 0.04, door.name
    # each true front is matched by a different patch
    matched = {id(_match(layout.fronts, d.X_world_door.position)) for d in truth}
    assert len(matched) == 5
    # the rest of the layout is untouched
    assert layout.walls == kitchen_scan.layout.walls
    assert layout.floor is kitchen_scan.layout.floor


def test_a_plane_without_seams_stays_whole() -> None:
    scene = Scene()
    room(scene)
    gen = np.random.default_rng(3)
    frames = [render(scene, X, rng=gen) for X in scan_poses(SCAN_EYE)[:3]]
    points = fuse_frames([(f.depth, f.K, f.X_world_camera) for f in frames], voxel_size_m=0.02)
    planes = segment_planes(points, viewpoint_world=SCAN_EYE, rng=np.random.default_rng(3))
    wall = classify_planes(planes, viewpoint_world=SCAN_EYE).walls[0]
    parts = split_front(wall, [(f.depth, f.rgb, f.K, f.X_world_camera) for f in frames])
    assert len(parts) == 1
    assert parts[0].kind == "front"
    np.testing.assert_allclose(parts[0].extent, wall.extent)


def test_a_plane_no_frame_sees_gives_nothing(kitchen_scan: Scan) -> None:
    front = kitchen_scan.layout.fronts[0]
    far = [(f.depth, f.rgb, f.K, f.X_world_camera) for f in kitchen_scan.frames[:1]]
    shifted = FrontPlane.from_polygon(
        "front", -front.normal, front.polygon_world + front.normal * 5.0, front.n_points
    )
    assert split_front(shifted, far) == []


def test_bad_parameters_are_rejected(kitchen_scan: Scan) -> None:
    front = kitchen_scan.layout.fronts[0]
    with pytest.raises(InvalidInputError, match="min_score"):
        split_front(front, _frames(kitchen_scan), min_score=1.5)
    with pytest.raises(InvalidInputError, match="cell_m"):
        split_front(front, _frames(kitchen_scan), cell_m=0.0)


def test_two_handles_on_one_region_force_a_cut_between_them(kitchen_scan: Scan) -> None:
    # the seams alone are made too weak to cut (depth only, every line must be all seams);
    # the handles force the cuts
    frames = _frames(kitchen_scan, colour=False)
    handles = np.array([h.position_world for h in kitchen_scan.scene.handles])
    weak = split_fronts(kitchen_scan.layout, frames, min_score=1.0)
    forced = split_fronts(
        kitchen_scan.layout, frames, min_score=1.0, handles_world=handles, handle_score=0.1
    )

    def holding(fronts) -> list[int]:
        return [int(np.count_nonzero(f.contains(handles))) for f in fronts]

    print(
        "handles per front, seams only:",
        holding(weak.fronts),
        "with handles:",
        holding(forced.fronts),
    )
    assert max(holding(weak.fronts)) >= 2  # without the handles, fronts stay merged
    assert max(holding(forced.fronts)) == 1  # one handle per front
    assert sum(holding(forced.fronts)) == len(handles)
    # a handle far off the plane is ignored
    away = handles + np.array([-0.5, 0.0, 0.0])
    assert len(
        split_fronts(kitchen_scan.layout, frames, min_score=1.0, handles_world=away).fronts
    ) == len(weak.fronts)
