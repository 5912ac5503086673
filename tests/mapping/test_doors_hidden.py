"""Door candidates cut by an occluder (the robot's own torso): hidden sides and recall."""

from __future__ import annotations

import numpy as np
import pytest

from articulation.errors import InvalidInputError, NotFoundError
from mapping import (
    DoorCandidate,
    DoorFeatures,
    completed_features,
    detect_door_candidates,
    door_features,
    door_similarity,
    pixel_to_point,
    recall,
)
from tests.mapping.synthetic import Frame, K, kitchen, look_at, render

TARGET = (2.4, -0.25, 0.5)


def _frame(eye, seed: int, *, cut_below_m: float | None = None) -> Frame:
    """A frame of the synthetic kitchen; with ``cut_below_m``, the robot's torso hides the
    image below the line where the fronts' plane is at that height: dark and nearer than
    the sensor's minimum range (no return)."""
    scene = kitchen()
    f = render(scene, look_at(eye, TARGET), rng=np.random.default_rng(seed))
    if cut_below_m is not None:
        door = next(d for d in scene.doors if d.name == "door_left")
        X = door.X_world_door
        n, c = X.rotation_matrix()[:, 0], X.position
        h, w = f.depth.shape
        v, u = np.mgrid[0:h, 0:w]
        rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((h, w))], -1)
        rays = rays @ f.X_world_camera.rotation_matrix().T
        o = f.X_world_camera.position
        t = ((c - o) @ n) / (rays @ n)  # each ray meets the fronts' plane here
        hidden = (t > 0) & (o[2] + t * rays[..., 2] < cut_below_m)
        f.depth[hidden] = np.nan
        f.rgb[hidden] = 30
    return f


def _pixel(f: Frame, point_world: np.ndarray) -> tuple[float, float]:
    cam = f.X_world_camera.inverse().transform_points(point_world[None])[0]
    return (
        float(K[0, 0] * cam[0] / cam[2] + K[0, 2]),
        float(K[1, 1] * cam[1] / cam[2] + K[1, 2]),
    )


def _door_left(f: Frame) -> tuple[DoorCandidate, np.ndarray, list[DoorCandidate]]:
    """The candidate around door_left's handle, the handle click's point, all candidates."""
    scene = kitchen()
    handle = next(h for h in scene.handles if h.name == "door_left")
    cands = detect_door_candidates(f.depth, f.rgb, f.K, f.X_world_camera)
    around = [c for c in cands if c.contains(handle.position_world, margin_m=0.03)]
    assert around, "no candidate around door_left's handle"
    c = max(around, key=lambda c: c.width_m * c.height_m)
    u, v = _pixel(f, handle.position_world)
    return c, pixel_to_point(u, v, f.depth, f.K, f.X_world_camera, c.plane), cands


def test_a_fully_seen_door_has_no_hidden_side() -> None:
    c, _, _ = _door_left(_frame((1.0, -0.2, 1.3), 41))
    assert c.height_m == pytest.approx(0.756, abs=0.02)
    assert c.hidden_sides == frozenset()


def test_a_door_cut_by_the_torso_has_its_bottom_hidden() -> None:
    c, _, _ = _door_left(_frame((1.0, -0.2, 1.3), 42, cut_below_m=0.3))
    # the rectangle ends at the occlusion (door bottom at 0.10 m): 0.2 m short
    assert c.height_m == pytest.approx(0.556, abs=0.03)
    assert c.hidden_sides == frozenset({"bottom"})


def test_recall_of_a_door_cut_differently_in_each_view() -> None:
    # taught from in front, the torso hiding the door below 0.3 m; recalled from 30 cm to
    # the side, hidden below 0.22 m: the visible rectangles differ by 8 cm in height
    taught_c, taught_p, _ = _door_left(_frame((1.0, -0.2, 1.3), 43, cut_below_m=0.3))
    stored = {"door_left": door_features(taught_c, taught_p)}
    c, p, cands = _door_left(_frame((1.0, 0.1, 1.3), 44, cut_below_m=0.22))
    assert "bottom" in c.hidden_sides
    seen = door_features(c, p)
    assert seen.hidden_sides == c.hidden_sides
    # the taught view saw less of the door than this one: its bottom was hidden as well
    assert stored["door_left"].hidden_sides == frozenset({"bottom"})
    # the seed's similarity of the visible rectangles alone is below the threshold ...
    assert door_similarity(seen, stored["door_left"]) < 0.2
    # ... the hidden bottom is compared where the taught door has it: recalled
    got = recall(cands, p, stored)
    assert got.door_id == "door_left"
    assert got.similarity >= 0.2
    assert got.features.door_height == pytest.approx(seen.door_height, abs=0.02)


def test_a_hidden_side_does_not_excuse_what_is_seen() -> None:
    stored = DoorFeatures(0.76, 0.6, 0.48, 0.24, 0.14)
    # a visible rectangle wider than the stored door, its bottom hidden: the width and the
    # handle's offset still count, only the bottom is completed
    seen = DoorFeatures(0.5, 0.9, 0.61, 0.39, 0.01, frozenset({"bottom"}))
    done, ref = completed_features(seen, stored)
    assert ref is not stored and ref.door_height == pytest.approx(0.76)
    assert done.door_width == pytest.approx(0.9)
    assert done.door_height == pytest.approx(0.76)
    assert door_similarity(done, ref) < 0.2
    # a hidden bottom already below the stored door's bottom stays where it is seen
    lower = DoorFeatures(0.86, 0.6, 0.43, 0.24, 0.19, frozenset({"bottom"}))
    kept, _ = completed_features(lower, stored)
    assert kept.door_height == pytest.approx(0.86)
    # ... unless the stored door's bottom was hidden too: both reach the lower one
    cut = DoorFeatures(0.76, 0.6, 0.48, 0.24, 0.14, frozenset({"bottom"}))
    a, b = completed_features(lower, cut)
    assert a.door_height == pytest.approx(0.86) and b.door_height == pytest.approx(0.86)
    assert door_similarity(a, b) == pytest.approx(0.25)
    # nothing hidden: the features are the inputs themselves
    plain = DoorFeatures(0.5, 0.9, 0.61, 0.39, 0.01)
    assert completed_features(plain, stored) == (plain, stored)


def test_unknown_hidden_side_names_are_refused() -> None:
    c, _, _ = _door_left(_frame((1.0, -0.2, 1.3), 45))
    from dataclasses import replace

    with pytest.raises(InvalidInputError, match="hidden_sides must be among"):
        replace(c, hidden_sides=frozenset({"below"}))
    with pytest.raises(InvalidInputError, match="hidden_sides must be among"):
        DoorFeatures(0.7, 0.6, 0.5, 0.2, 0.1, frozenset({"up"}))
    with pytest.raises(InvalidInputError, match="must be a set of side names"):
        DoorFeatures(0.7, 0.6, 0.5, 0.2, 0.1, "bottom")  # type: ignore[arg-type]


def test_recall_without_completion_would_fail() -> None:
    """The same partial views, the stored door taught from the fully seen front: the cut
    candidate matches only through its completed bottom."""
    full_c, full_p, _ = _door_left(_frame((1.0, -0.2, 1.3), 46))
    stored = {"door_left": door_features(full_c, full_p)}
    c, p, cands = _door_left(_frame((1.0, 0.1, 1.3), 47, cut_below_m=0.3))
    assert door_similarity(door_features(c, p), stored["door_left"]) < 0.2
    assert recall(cands, p, stored).door_id == "door_left"
    # and a cut candidate is never taken for a smaller stored door below the threshold
    small = {"small": DoorFeatures(0.3, 0.3, 0.6, 0.1, 0.05)}
    with pytest.raises(NotFoundError, match="threshold"):
        recall(cands, p, small)
