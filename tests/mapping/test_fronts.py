"""Splitting a counter run's front plane into the individual fronts along their seams."""

from __future__ import annotations

import numpy as np
import pytest

from articulation.errors import InvalidInputError
from mapping import (
    FrontPlane,
    SceneLayout,
    classify_planes,
    fuse_frames,
    segment_planes,
    split_front,
    split_fronts,
)
from tests.mapping.conftest import SCAN_EYE, Scan
from tests.mapping.synthetic import (
    DARK,
    DEFAULT_FURNITURE,
    Scene,
    _box,
    render,
    room,
    scan_poses,
)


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
        # measured: centres 0.4-0.8 cm off, sizes 0.1-1.2 cm small (each side made by a cut
        # grows to the cut line's centre; 0.6-1.3 cm and 1.1-2.3 cm without)
        assert err <= 0.015, door.name
        assert abs(best.extent[0] - door.width_m) <= 0.02, door.name
        assert abs(best.extent[1] - door.height_m) <= 0.02, door.name
    # each true front is matched by a different patch
    matched = {id(_match(layout.fronts, d.X_world_door.position)) for d in truth}
    assert len(matched) == 5
    # the rest of the layout is untouched
    assert layout.walls == kitchen_scan.layout.walls
    assert layout.floor is kitchen_scan.layout.floor


def test_fronts_reach_the_seams_they_were_cut_at(kitchen_scan: Scan) -> None:
    # a cut drops the 5 grid lines of its seam band; each side grows back to the line's
    # centre, so the fronts lose about half a gap each instead of a 1.25 cm strip
    frames = _frames(kitchen_scan)
    grown = split_fronts(kitchen_scan.layout, frames)
    cut = split_fronts(kitchen_scan.layout, frames, grow_to_cuts=False)
    for door in kitchen_scan.scene.doors:
        g = _match(grown.fronts, door.X_world_door.position)
        c = _match(cut.fronts, door.X_world_door.position)
        assert np.all(g.extent >= c.extent - 1e-9), door.name
        assert np.max(g.extent - c.extent) >= 0.009, door.name  # measured 1.0-1.6 cm
    total = lambda fronts: sum(float(f.extent[0] * f.extent[1]) for f in fronts)  # noqa: E731
    assert total(grown.fronts) > total(cut.fronts) + 0.02


def _two_colour_unit(seed: int) -> tuple[list[tuple], SceneLayout]:
    """A drawer front flush on a fixed panel, no gap between them: the same luma, other
    colours (a beige in shade above a grey-blue panel, as in the simulated kitchen4)."""
    scene = Scene()
    room(scene)
    F = DEFAULT_FURNITURE
    scene.boxes.append(_box(F, [-0.58, -0.3, 0.0], [-0.02, 0.3, 0.86], DARK, "carcass"))
    scene.boxes.append(_box(F, [-0.02, -0.3, 0.0], [0.0, 0.3, 0.5], (100, 110, 126), "panel"))
    scene.boxes.append(_box(F, [-0.02, -0.3, 0.5], [0.0, 0.3, 0.86], (120, 106, 90), "drawer"))
    gen = np.random.default_rng(seed)
    frames = [render(scene, X, rng=gen) for X in scan_poses(SCAN_EYE)]
    points = fuse_frames([(f.depth, f.K, f.X_world_camera) for f in frames], voxel_size_m=0.02)
    planes = segment_planes(points, viewpoint_world=SCAN_EYE, rng=np.random.default_rng(seed))
    layout = classify_planes(planes, viewpoint_world=SCAN_EYE)
    return [(f.depth, f.rgb, f.K, f.X_world_camera) for f in frames], layout


def test_a_seam_of_colour_alone_cuts_with_colour_edges() -> None:
    frames, layout = _two_colour_unit(11)
    assert len(layout.fronts) == 1
    luma = split_fronts(layout, frames, colour_edges=False).fronts
    colour = split_fronts(layout, frames).fronts
    assert len(luma) == 1  # no depth step, no luma step: one front
    assert len(colour) == 2
    drawer = max(colour, key=lambda f: float(f.X_world_plane.position[2]))
    print("drawer", np.round(drawer.X_world_plane.position, 3), np.round(drawer.extent, 3))
    assert abs(float(drawer.X_world_plane.position[2]) - 0.68) <= 0.015  # measured 0.686
    assert abs(float(drawer.extent[1]) - 0.36) <= 0.025  # measured 0.345
    assert abs(float(drawer.extent[0]) - 0.6) <= 0.02


def test_depth_noise_far_away_cuts_no_seam() -> None:
    # a bare wall 2.7 m away, depth only: at that range the noise puts many pixels more than
    # 1 cm behind the plane; 3 sigma of the sensor's noise (depth_sigma_k z^2) does not
    scene = Scene()
    room(scene)
    eye = np.array([0.3, 0.0, 1.4])
    gen = np.random.default_rng(3)
    frames = [render(scene, X, rng=gen) for X in scan_poses(eye)[:3]]
    points = fuse_frames([(f.depth, f.K, f.X_world_camera) for f in frames], voxel_size_m=0.02)
    planes = segment_planes(points, viewpoint_world=eye, rng=np.random.default_rng(3))
    wall = classify_planes(planes, viewpoint_world=eye).walls[0]
    depth_only = [(f.depth, None, f.K, f.X_world_camera) for f in frames]
    assert len(split_front(wall, depth_only)) == 1
    assert len(split_front(wall, depth_only, min_score=0.4)) == 1
    assert len(split_front(wall, depth_only, min_score=0.4, depth_sigma_k=0.0)) > 5  # 29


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
    with pytest.raises(InvalidInputError, match="depth_sigma_k"):
        split_front(front, _frames(kitchen_scan), depth_sigma_k=-0.001)


def test_two_handles_on_one_region_force_a_cut_between_them(kitchen_scan: Scan) -> None:
    # the seams alone are made too weak to cut (depth only, every line must be all seams);
    # the handles force the cuts (at a line score of 0.05: a pixel counts as behind the
    # plane only 3 sigma of the depth noise behind it, so a depth-only seam scores low)
    frames = _frames(kitchen_scan, colour=False)
    handles = np.array([h.position_world for h in kitchen_scan.scene.handles])
    weak = split_fronts(kitchen_scan.layout, frames, min_score=1.0)
    forced = split_fronts(
        kitchen_scan.layout, frames, min_score=1.0, handles_world=handles, handle_score=0.05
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
