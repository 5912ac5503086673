"""Handle detection: geometric and specular detectors, merging, verification, kinds."""

from __future__ import annotations

import numpy as np
import pytest

from articulation import Pose
from articulation.errors import InvalidInputError, NotFoundError
from mapping import (
    HandleDetection,
    ScenePlane,
    classify_handle_kind,
    closest_to,
    combine_handle_kind,
    depth_to_points_world,
    detect_handles,
    detect_handles_geometric,
    detect_handles_specular,
    handle_end_states,
)
from tests.mapping.conftest import Scan
from tests.mapping.synthetic import (
    DEFAULT_FURNITURE,
    METAL,
    SHINY,
    Scene,
    _box,
    add_handle,
    kitchen,
    look_at,
    render,
)

VIEW = look_at((1.1, -0.2, 1.3), (2.4, -0.2, 0.5))


def _match(scene: Scene, dets: list[HandleDetection], tol_m: float) -> dict[str, HandleDetection]:
    out = {}
    for h in scene.handles:
        near = [d for d in dets if np.linalg.norm(d.position - h.position_world) < tol_m]
        if near:
            out[h.name] = near[0]
    return out


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(float(a @ b))))))


@pytest.mark.parametrize("eye", [(1.1, -0.2, 1.3), (1.3, 0.3, 1.1)])
def test_geometric_detector_finds_every_handle(kitchen_scan: Scan, eye) -> None:
    scene = kitchen()
    f = render(scene, look_at(eye, (2.4, -0.2, 0.5)), rng=np.random.default_rng(11))
    points = depth_to_points_world(f.depth, f.K, f.X_world_camera)
    dets = detect_handles_geometric(points, kitchen_scan.layout.fronts)
    found = _match(scene, dets, 0.015)
    assert sorted(found) == sorted(h.name for h in scene.handles)
    assert len(dets) == len(scene.handles)  # nothing else stands out of the fronts
    for h in scene.handles:
        d = found[h.name]
        assert d.kind == h.kind and not d.specular
        assert _angle_deg(d.X_world_handle.rotation_matrix()[:, 0], np.array([-1.0, 0, 0])) < 2
        if h.kind != "knob":
            assert _angle_deg(d.direction, h.direction_world) < 5
            assert d.length_m == pytest.approx(h.length_m, abs=0.02)


def test_specular_handles_are_found_through_depth_holes(kitchen_scan: Scan) -> None:
    scene = kitchen(specular=True)
    f = render(scene, VIEW, rng=np.random.default_rng(12))
    fronts = kitchen_scan.layout.fronts
    points = depth_to_points_world(f.depth, f.K, f.X_world_camera)
    assert detect_handles_geometric(points, fronts) == []  # no depth on shiny handles
    dets = detect_handles_specular(f.depth, f.rgb, f.K, f.X_world_camera, fronts)
    found = _match(scene, dets, 0.02)
    assert sorted(found) == sorted(h.name for h in scene.handles)
    assert len(dets) == len(scene.handles)
    for h in scene.handles:
        d = found[h.name]
        assert d.specular and d.kind == h.kind
        if h.kind != "knob":
            assert _angle_deg(d.direction, h.direction_world) < 8


def test_combined_detector_merges_and_verifies(kitchen_scan: Scan) -> None:
    scene = kitchen()
    # make only the left door's handle shiny: one specular and four geometric detections
    for b in scene.boxes:
        b.specular = b.label == "door_left" and b.colour != (200, 175, 135)
    f = render(scene, VIEW, rng=np.random.default_rng(13))
    dets = detect_handles(f.depth, f.rgb, f.K, f.X_world_camera, kitchen_scan.layout.fronts)
    found = _match(scene, dets, 0.02)
    assert len(dets) == 5 and len(found) == 5
    assert [d.name for d in scene.handles if found[d.name].specular] == ["door_left"]
    stored = next(h for h in scene.handles if h.name == "drawer_1")
    X_stored = Pose(stored.position_world + np.array([0.0, 0.03, -0.02]))  # the map is a bit off
    assert closest_to(dets, X_stored) is found["drawer_1"]
    with pytest.raises(NotFoundError, match=r"within 0\.15 m"):
        closest_to(dets, Pose((0.0, 0.0, 0.0)))
    with pytest.raises(NotFoundError):
        closest_to([], X_stored)


def _grid_eyes() -> list[np.ndarray]:
    """The seed's 3 x 3 grid of 0.7 m x 0.5 m (lateral x distance) in front of the unit."""
    return [
        np.array([2.4 - dist, lateral, 1.25])
        for dist in (0.95, 1.2, 1.45)
        for lateral in (-0.5, -0.15, 0.2)
    ]


def test_handle_detection_grid(kitchen_scan: Scan) -> None:
    """The seed paper's grid test: 2 shiny and 2 plain handles seen from the 9 vertices
    (one measurement per vertex here, 3 in benchmarks/perception.py)."""
    scene = kitchen()
    shiny = {"door_left", "drawer_1"}
    for b in scene.boxes:
        b.specular = b.label in shiny and b.colour != (200, 175, 135)
    targets = [h for h in scene.handles if h.name in shiny | {"door_right", "drawer_0"}]
    hits = {True: 0, False: 0}
    errors: dict[bool, list[float]] = {True: [], False: []}
    gen = np.random.default_rng(21)
    for eye in _grid_eyes():
        f = render(scene, look_at(eye, (2.4, -0.45, 0.5)), rng=gen)
        dets = detect_handles(f.depth, f.rgb, f.K, f.X_world_camera, kitchen_scan.layout.fronts)
        for h in targets:
            specular = h.name in shiny
            near = [d for d in dets if np.linalg.norm(d.position - h.position_world) < 0.03]
            if near and near[0].specular == specular:
                hits[specular] += 1
                errors[specular].append(float(np.linalg.norm(near[0].position - h.position_world)))
    for specular in (True, False):
        assert hits[specular] / (2 * len(_grid_eyes())) >= 0.98
        assert float(np.mean(errors[specular])) < 0.012


def test_non_handles_are_rejected(kitchen_scan: Scan) -> None:
    scene = kitchen(specular=False)
    scene.handles = []
    scene.boxes = [
        b
        for b in scene.boxes
        if b.colour in ((200, 175, 135),) or ("door" not in b.label and "drawer" not in b.label)
    ]
    F = DEFAULT_FURNITURE
    # a big flat box on the left door (too wide), a shiny sticker (too big), a speck
    scene.boxes.append(_box(F, [0.0, -0.5, 0.3], [0.04, -0.2, 0.55], (90, 120, 90), "parcel"))
    scene.boxes.append(
        _box(F, [0.0, 0.65, 0.4], [0.002, 1.05, 0.58], (240, 240, 240), "sticker", specular=True)
    )
    scene.boxes.append(_box(F, [0.0, 0.2, 0.4], [0.003, 0.207, 0.407], (240,) * 3, "speck", True))
    f = render(scene, VIEW, rng=np.random.default_rng(14))
    dets = detect_handles(f.depth, f.rgb, f.K, f.X_world_camera, kitchen_scan.layout.fronts)
    assert dets == []


@pytest.mark.parametrize("specular", [False, True])
def test_a_lever_is_classified_as_lever(kitchen_scan: Scan, specular: bool) -> None:
    scene = kitchen()
    scene.boxes = [
        b for b in scene.boxes if not (b.label == "door_left" and b.colour != (200, 175, 135))
    ]
    scene.handles = [h for h in scene.handles if h.name != "door_left"]
    add_handle(scene, DEFAULT_FURNITURE, "lever", "lever", -0.45, 0.6, specular=specular)
    f = render(scene, VIEW, rng=np.random.default_rng(15))
    dets = detect_handles(f.depth, f.rgb, f.K, f.X_world_camera, kitchen_scan.layout.fronts)
    lever = next(h for h in scene.handles if h.name == "lever")
    found = _match(scene, dets, 0.03)
    assert found["lever"].kind == "lever"
    assert found["lever"].specular == specular
    assert _angle_deg(found["lever"].direction, lever.direction_world) < 8
    assert {found[n].kind for n in found if n != "lever"} == {"bar", "knob"}


def test_kind_rules_on_plain_points(rng: np.random.Generator) -> None:
    bar_along = rng.uniform(-0.08, 0.08, 400)
    assert classify_handle_kind(bar_along, rng.uniform(-0.006, 0.006, 400)) == "bar"
    assert (
        classify_handle_kind(rng.uniform(-0.015, 0.015, 200), rng.uniform(-0.015, 0.015, 200))
        == "knob"
    )
    rose = np.column_stack([rng.uniform(-0.065, -0.005, 300), rng.uniform(-0.03, 0.03, 300)])
    grip = np.column_stack([rng.uniform(-0.065, 0.065, 300), rng.uniform(-0.01, 0.01, 300)])
    pts = np.vstack([rose[rose[:, 0] < -0.035], grip])
    assert classify_handle_kind(pts[:, 0], pts[:, 1]) == "lever"


@pytest.mark.parametrize(
    ("eye", "target"),
    [
        ((1.1, -0.2, 1.3), (2.4, -0.2, 0.5)),
        ((1.5, 0.4, 1.0), (2.4, -0.6, 0.4)),
        ((0.8, -1.0, 1.6), (2.4, 0.1, 0.6)),
    ],
)
def test_combined_detector_back_projects_only_near_the_fronts_with_the_same_result(
    kitchen_scan: Scan, eye, target
) -> None:
    # detect_handles back-projects only the pixels that can hold a handle of a front (and the
    # front's points next to each cluster): every detection as from the whole cloud
    f = render(kitchen(door_angle=0.3), look_at(eye, target), rng=np.random.default_rng(17))
    fronts = kitchen_scan.layout.fronts
    whole = detect_handles_geometric(depth_to_points_world(f.depth, f.K, f.X_world_camera), fronts)
    merged = detect_handles(f.depth, f.rgb, f.K, f.X_world_camera, fronts)
    part = [d for d in merged if not d.specular]
    assert len(whole) >= 3 and len(part) == len(whole)
    for a, b in zip(whole, part, strict=True):
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.X_world_handle.quaternion, b.X_world_handle.quaternion)
        np.testing.assert_array_equal(a.points_world, b.points_world)
        assert (a.kind, a.ends, a.score, a.length_m, a.width_m) == (
            b.kind,
            b.ends,
            b.score,
            b.length_m,
            b.width_m,
        )
    with pytest.raises(InvalidInputError, match="h_d"):
        detect_handles(f.depth, f.rgb, f.K, f.X_world_camera, fronts, h_d=0.01)


def test_detectors_validate_their_inputs(kitchen_scan: Scan) -> None:
    fronts = kitchen_scan.layout.fronts
    with pytest.raises(InvalidInputError, match="h_d"):
        detect_handles_geometric(np.zeros((10, 3)), fronts, h_d=0.005)
    depth = np.ones((48, 64), np.float32)
    with pytest.raises(InvalidInputError, match="rgb"):
        detect_handles_specular(
            depth, np.zeros((48, 64), np.uint8), np.eye(3), Pose.identity(), fronts
        )


def _grip_points(rng: np.random.Generator, length: float, posts: tuple[float, ...]):
    """A grip 0.027-0.053 m out of the front (the simulator's bar) plus post points.

    Returns (along, protrusion) of the handle and the along-coordinates of front points
    seen behind the grip (everywhere but under the posts).
    """
    along = rng.uniform(-length / 2, length / 2, 300)
    prot = rng.uniform(0.027, 0.053, 300)
    for p in posts:  # a 12 mm post 6-18 mm inside an end, 12-27 mm out (the seen part)
        along = np.concatenate([along, p + rng.uniform(-0.006, 0.006, 8)])
        prot = np.concatenate([prot, rng.uniform(0.013, 0.024, 8)])
    front = rng.uniform(-length / 2, length / 2, 400)
    for p in posts:
        front = front[np.abs(front - p) > 0.006]
    return along, prot, front


def test_end_states_tell_a_bar_from_a_lever(rng: np.random.Generator) -> None:
    L = 0.14
    lo_post, hi_post = -L / 2 + 0.012, L / 2 - 0.012
    a, d, f = _grip_points(rng, L, (lo_post, hi_post))
    assert handle_end_states(a, d, f) == ("attached", "attached")
    a, d, f = _grip_points(rng, L, (lo_post,))
    assert handle_end_states(a, d, f) == ("attached", "free")
    # the free end hidden behind the grip (no front seen there): unknown, not free
    assert handle_end_states(a, d, f[f < 0.0]) == ("attached", "unknown")
    across = rng.uniform(-0.007, 0.007, len(a))
    assert classify_handle_kind(a, across, ends=("attached", "free")) == "lever"
    assert classify_handle_kind(a, across, ends=("attached", "attached")) == "bar"
    assert classify_handle_kind(a, across, ends=("unknown", "unknown")) == "bar"
    # a long bar is never a lever; a narrow one-sided profile is no rose
    long_a = rng.uniform(-0.15, 0.15, 400)
    assert (
        classify_handle_kind(long_a, rng.uniform(-0.007, 0.007, 400), ends=("attached", "free"))
        == "bar"
    )


def test_combined_kind_is_the_majority_of_the_views(kitchen_scan: Scan) -> None:
    front = kitchen_scan.layout.fronts[0]

    def det(ends, kind="bar", specular=False):
        return HandleDetection(
            Pose.identity(), kind, 0.12, 0.014, specular, 1.0, np.zeros((0, 3)), front, ends
        )

    # a vertical lever seen from above: the free top end in two views, a stray post in one
    views = [det(("unknown", "attached")), det(("unknown", "free")), det(("unknown", "free"))]
    assert combine_handle_kind(views) == "lever"
    # a bar: one view sees a post at each end, another misses the lower one
    assert combine_handle_kind([det(("attached", "attached")), det(("free", "attached"))]) == "bar"
    assert combine_handle_kind([det(("unknown", "unknown"), "knob")] * 2) == "knob"
    assert combine_handle_kind([det(("unknown", "unknown"), "lever", True)]) == "lever"
    with pytest.raises(InvalidInputError, match="at least one"):
        combine_handle_kind([])


def _door_left_front(shift_y_m: float) -> ScenePlane:
    """The left door's front (world y from 0.002 to 0.598, x = 2.4) moved along y, as a
    prior map's front a few cm off."""
    y0, y1 = 0.002 + shift_y_m, 0.598 + shift_y_m
    poly = np.array([[2.4, y0, 0.102], [2.4, y1, 0.102], [2.4, y1, 0.858], [2.4, y0, 0.858]])
    return ScenePlane.from_polygon("front", (-1.0, 0.0, 0.0), poly, 1000).with_kind("front")


@pytest.mark.parametrize("eye", [(1.1, -0.2, 1.3), (1.3, -0.1, 1.2)])
def test_a_shiny_handle_near_an_edge_of_a_front_a_few_cm_off_is_found(eye) -> None:
    """kitchen5's fridge (cabinets protocol): a shiny vertical bar 5 cm from the front's edge,
    the prior front 3-5 cm off towards it. The ROI (shrunk by 1.5 cm) cuts the handle's hole;
    the rest of the hole lies beyond the ROI but on the front, and must not count as the
    invalid region around the front (it did: the handle was dropped)."""
    scene = kitchen(specular=True)
    h = next(x for x in scene.handles if x.name == "door_left")  # 5.8 cm from the door's edge
    front = _door_left_front(0.048)  # the handle 1 cm inside the polygon's edge
    f = render(scene, look_at(eye, h.position_world), rng=np.random.default_rng(1))
    args = (f.depth, f.rgb, f.K, f.X_world_camera, [front])
    dets = detect_handles_specular(*args)
    assert len(dets) == 1
    assert np.linalg.norm(dets[0].position[1:] - h.position_world[1:]) < 0.01
    assert _angle_deg(dets[0].direction, h.direction_world) < 8
    assert detect_handles_specular(*args, outside_grace_m=0.0) == []  # the old rule


def test_a_shiny_thing_reaching_well_beyond_a_front_is_still_no_handle() -> None:
    scene = kitchen(specular=False)
    scene.boxes = [b for b in scene.boxes if not (b.label == "door_left" and b.colour == METAL)]
    scene.handles = []
    # a shiny tray leaning over the door's edge: 2.4 cm of it on the ROI, 15 cm beyond
    F = DEFAULT_FURNITURE
    scene.boxes.append(_box(F, [0.0, -0.04, 0.55], [0.01, 0.15, 0.65], SHINY, "tray", True))
    front = _door_left_front(0.0)
    for eye in [(1.1, -0.2, 1.3), (1.3, 0.3, 1.2)]:
        f = render(scene, look_at(eye, (2.4, 0.0, 0.6)), rng=np.random.default_rng(2))
        assert detect_handles_specular(f.depth, f.rgb, f.K, f.X_world_camera, [front]) == []
