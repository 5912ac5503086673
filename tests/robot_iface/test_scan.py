"""Room scan in the simulated kitchen1: fronts and handles into the map, door candidates.

Ground truth (``SimWorld``) is read here, on the evaluation side only; ``scan_room`` sees
the ``Robot`` protocol alone.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import mapping
from articulation import Pose
from articulation.errors import InvalidInputError, NotFoundError
from knowledge import SemanticMap
from robot_iface.eval._fronts import match_fronts
from robot_iface.robot import BasePose, RGBDFrame
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.skills._scan import ScannedObject, ScanResult, look_for_handle, scan_room

pytestmark = pytest.mark.sim

KITCHEN = "https://example.org/kitchen1"
# Handles below about 1.9 m are reachable (docs/sim.md); upper_door_right's is at 2.0 m.
REACHABLE = (
    "drawer_top_left",
    "drawer_middle_left",  # specular round bar
    "drawer_bottom_left",
    "cabinet_door_middle",
    "dishwasher",  # specular bar
)
DOOR = "kitchen1/cabinet_door_middle"
DOOR_SIZE = (0.6, 0.76)  # width, height of the front (kitchen1.toml)


@pytest.fixture(scope="module")
def robot() -> Iterator[SimRobot]:
    with SimRobot(SimConfig(kitchen="kitchen1", seed=0)) as r:
        yield r


@pytest.fixture(scope="module")
def scanned(robot: SimRobot) -> tuple[ScanResult, SemanticMap]:
    smap = SemanticMap.open("memory:")
    return scan_room(robot, smap, KITCHEN, robot_name="r1"), smap


def _handle_errors(result: ScanResult, robot: SimRobot) -> dict[str, float]:
    found = np.array([o.handle.pose.position for o in result.objects])  # type: ignore[union-attr]
    errors = {}
    for name in REACHABLE:
        true = robot.world.handle_pose(f"kitchen1/{name}").position
        errors[name] = float(np.min(np.linalg.norm(found - true, axis=1)))
    return errors


def test_scan_finds_fronts_and_reachable_handles(
    scanned: tuple[ScanResult, SemanticMap], robot: SimRobot
) -> None:
    result, _ = scanned
    assert len(result.layout.fronts) >= 1
    # four head targets, plus two looking beside the upper run (the fixed box and the
    # upper door, both cut by the high view at a side and at the top)
    assert len(result.frames) == 6
    errors = _handle_errors(result, robot)
    print("handle errors (m):", {k: round(v, 4) for k, v in errors.items()})
    within = [e <= 0.03 for e in errors.values()]
    assert sum(within) / len(within) >= 0.8, errors
    # a specular handle is found through its depth hole
    assert errors["dishwasher"] <= 0.03
    specular = [o for o in result.objects if o.handle.specular]
    assert specular
    # no handle where there is none: every object lies within 5 cm of a true handle
    truth = [robot.world.handle_pose(f"kitchen1/{n}").position for n in REACHABLE]
    truth.append(robot.world.handle_pose("kitchen1/upper_door_right").position)
    for o in result.objects:
        d = min(np.linalg.norm(o.handle.pose.position - t) for t in truth)  # type: ignore[union-attr]
        assert d <= 0.05, (o.record.iri, o.handle.pose)


def test_scan_writes_the_prior_map(scanned: tuple[ScanResult, SemanticMap]) -> None:
    result, smap = scanned
    written = smap.list_objects(kitchen=KITCHEN)
    assert {o.iri for o in written} == {o.record.iri for o in result.objects}
    assert smap.validate() == []
    for o in result.objects:
        h = smap.handle_of(o.record.iri)
        assert h.kind == o.handle.kind
        assert h.specular == o.handle.specular
        assert h.pose is not None and o.handle.pose is not None
        assert np.allclose(h.pose.position, o.handle.pose.position, atol=1e-9)
        # grasp frame: x out of the front, towards the robot (fronts face -y)
        assert h.pose.rotation_matrix()[1, 0] < -0.95


def test_scan_guesses_kinds_and_door_fronts(
    scanned: tuple[ScanResult, SemanticMap], robot: SimRobot
) -> None:
    result, _ = scanned

    def object_at(name: str) -> ScannedObject:
        true = robot.world.handle_pose(f"kitchen1/{name}").position
        return min(
            result.objects,
            key=lambda o: float(np.linalg.norm(o.handle.pose.position - true)),  # type: ignore[union-attr]
        )

    for name in ("drawer_top_left", "drawer_middle_left", "drawer_bottom_left"):
        assert object_at(name).record.kind == "drawer", name
    # both tall fronts (the dishwasher's too: a kind guessed from the shape alone)
    for name, centre in (
        ("cabinet_door_middle", (1.2, 2.8, 0.48)),
        ("dishwasher", (1.8, 2.8, 0.48)),
    ):
        o = object_at(name)
        assert o.record.kind == "cabinet_door", name
        assert o.candidate is not None and o.record.pose is not None and o.record.size is not None
        assert np.linalg.norm(o.record.pose.position - np.array(centre)) <= 0.02, name
        assert np.allclose(o.record.size[:2], (0.6, 0.76), atol=0.02), name


def _door_front_centre(robot: SimRobot, q: float) -> np.ndarray:
    """True centre of the door leaf's outer surface at opening q (world)."""
    gt = robot.world.ground_truth(DOOR)
    closed = np.array([1.2, 2.8, 0.48])
    R = Rotation.from_rotvec(gt.axis_direction_world * q).as_matrix()
    return gt.axis_point_world + R @ (closed - gt.axis_point_world)


@pytest.mark.parametrize("q", [0.0])
def test_door_candidates_closed_door(robot: SimRobot, q: float) -> None:
    robot.world.set_opening(DOOR, q)
    try:
        true = _door_front_centre(robot, q)
        robot.point_head(true)
        frame = robot.capture()
        cands = mapping.detect_door_candidates(
            frame.depth_m, frame.rgb, frame.intrinsics.matrix(), frame.X_world_camera
        )
    finally:
        robot.world.set_opening(DOOR, 0.0)
    assert cands
    best = min(cands, key=lambda c: float(np.linalg.norm(c.X_world_door.position - true)))
    err = float(np.linalg.norm(best.X_world_door.position - true))
    print(f"q={q}: centre error {err:.3f} m, size {best.width_m:.3f} x {best.height_m:.3f}")
    # The robot's own body hides the bottom of the front: the candidate is short at the bottom,
    # so its centre sits a few cm high; across the front it is exact.
    assert err <= 0.06
    assert float(np.linalg.norm(best.X_world_door.position[:2] - true[:2])) <= 0.02
    assert abs(best.width_m - DOOR_SIZE[0]) <= 0.02
    assert DOOR_SIZE[1] - 0.2 <= best.height_m <= DOOR_SIZE[1] + 0.02


def _leaf_normal(robot: SimRobot, q: float) -> np.ndarray:
    gt = robot.world.ground_truth(DOOR)
    return Rotation.from_rotvec(gt.axis_direction_world * q).as_matrix() @ np.array([0, -1.0, 0])


@pytest.mark.parametrize(
    ("q", "back_m", "side_m"), [(0.3, 1.6, 0.0), (0.5, 1.3, 0.0), (0.5, 1.6, 0.4)]
)
def test_a_half_open_door_leaf_is_a_candidate(
    robot: SimRobot, q: float, back_m: float, side_m: float
) -> None:
    # The leaf is a vertical plane at an angle to the room: found from its depth region.
    start = robot.base_pose()
    robot.world.set_opening(DOOR, q)
    try:
        robot.reset_base(BasePose(1.2 + side_m, 2.8 - back_m, np.pi / 2))
        true = _door_front_centre(robot, q)
        robot.point_head(true)
        frame = robot.capture()
    finally:
        robot.world.set_opening(DOOR, 0.0)
        robot.reset_base(start)
    cands = mapping.detect_door_candidates(
        frame.depth_m, frame.rgb, frame.intrinsics.matrix(), frame.X_world_camera
    )
    normal = _leaf_normal(robot, q)
    leaf = [c for c in cands if float(c.X_world_door.rotation_matrix()[:, 0] @ normal) > 0.99]
    assert leaf, [np.round(c.X_world_door.position, 2) for c in cands]
    best = min(leaf, key=lambda c: float(np.linalg.norm(c.X_world_door.position - true)))
    err = float(np.linalg.norm(best.X_world_door.position - true))
    print(
        f"q={q} from {back_m} m: leaf centre error {err:.3f} m, {best.width_m:.3f} x {best.height_m:.3f}"
    )
    assert err <= 0.04
    assert abs(best.width_m - DOOR_SIZE[0]) <= 0.03
    assert DOOR_SIZE[1] - 0.08 <= best.height_m <= DOOR_SIZE[1] + 0.02


def test_from_the_start_pose_the_leaf_is_found_with_its_bottom_hidden(robot: SimRobot) -> None:
    # Regression too: pixels with a finite normal but no point made the offset histogram
    # NaN (ValueError). The robot's own body hides the leaf's bottom from the start pose.
    robot.world.set_opening(DOOR, 0.5)
    try:
        true = _door_front_centre(robot, 0.5)
        robot.point_head(true)
        frame = robot.capture()
    finally:
        robot.world.set_opening(DOOR, 0.0)
    cands = mapping.detect_door_candidates(
        frame.depth_m, frame.rgb, frame.intrinsics.matrix(), frame.X_world_camera
    )
    assert all(np.isfinite(c.X_world_door.position).all() for c in cands)
    normal = _leaf_normal(robot, 0.5)
    leaf = [c for c in cands if float(c.X_world_door.rotation_matrix()[:, 0] @ normal) > 0.99]
    assert leaf
    best = leaf[0]
    # across the leaf exact, its top right; the visible height only
    assert float(np.linalg.norm(best.X_world_door.position[:2] - true[:2])) <= 0.02
    assert abs(best.width_m - DOOR_SIZE[0]) <= 0.03
    top = best.X_world_door.position[2] + best.height_m / 2
    assert abs(top - (true[2] + DOOR_SIZE[1] / 2)) <= 0.03


# --- the five seed kitchens: individual fronts, handle precision and recall -------------------

#: Fronts found right (IoU >= 0.7 against the spec's rectangle, one-to-one) in each
#: kitchen: all 29 (18 before the lip trim and the cut between two handles, 22 before
#: looking above cut fronts, 24 before colour edges, fronts grown to their cuts, noise-scaled
#: depth seams, planes refitted per patch and looking beside fronts cut at a side; see
#: docs/perception.md).
SEPARATED = {
    "kitchen1": (
        "drawer_top_left",
        "drawer_middle_left",
        "drawer_bottom_left",
        "cabinet_door_middle",
        "dishwasher",
        "upper_door_right",  # a frame looking beside it (cut at the high view's side)
    ),
    # the fridge (1.85 m tall) only with the extra frame looking above it (look_up)
    "kitchen2": ("fridge", "drawer_top", "drawer_pots", "door_left_hinged", "door_right_hinged"),
    "kitchen3": ("drawer_heavy", "drawer_upper", "door_right_hinged", "door_left_hinged"),
    # the middle drawer: cut from the panel below it by the colour edge alone
    "kitchen4": ("drawer_top", "drawer_middle", "door_left_hinged"),
    "kitchen5": (
        "fridge",  # look_up, and its two pieces of the second split stacked
        "drawer_top",
        "drawer_middle",
        "drawer_heavy",
        "dishwasher",
        "door_pair_left",
        "door_pair_right",
        "drawer_right_top",  # grown to its cuts: 9 cm tall before, dropped as a lip
        "door_right_lower",
        "upper_door_left",  # the upper run on one refitted plane, looked above
        "upper_door_right",  # looked beside, its two pieces stacked
    ),
}


@pytest.fixture(scope="module")
def kitchen_scans() -> dict[str, tuple[ScanResult, dict[str, object]]]:
    out = {}
    for name in sorted(SEPARATED):
        with SimRobot(SimConfig(kitchen=name, seed=0)) as r:
            result = scan_room(r, SemanticMap.open("memory:"), f"https://example.org/{name}")
            truth = {o.name: o for o in r.world.kitchen.objects}
            handles = {n: r.world.handle_pose(o.object_id).position for n, o in truth.items()}
        out[name] = (result, {"objects": truth, "handles": handles})
    return out


def test_each_front_of_a_counter_run_gets_its_own_polygon(kitchen_scans) -> None:
    right_total = 0
    for name, (result, truth) in kitchen_scans.items():
        objects = truth["objects"]
        truths = {n: (o.X_world_object(), (o.width_m, o.height_m)) for n, o in objects.items()}
        matches = match_fronts(result.fronts, truths)
        right = [n for n, m in matches.items() if m.right]
        right_total += len(right)
        print(
            f"{name}: {len(right)} / {len(matches)} fronts right;",
            ", ".join(f"{n} {m.iou:.2f}" for n, m in matches.items()),
        )
        for obj_name in SEPARATED[name]:
            m = matches[obj_name]
            assert m.right, (name, obj_name, m.iou)
            assert m.front is not None
            err = float(
                np.linalg.norm(
                    m.front.X_world_plane.position - np.array(objects[obj_name].position)
                )
            )
            assert err <= 0.07, (name, obj_name, err)  # measured <= 4.3 cm
        # before the split, each counter run was one front
        assert len(result.fronts) > len(result.layout.fronts), name
    assert right_total == 29  # 24 at the start of session 6 (22 before look_up)


def test_handle_precision_and_recall_over_the_seed_kitchens(kitchen_scans) -> None:
    tp = fp = found = total = 0
    for result, truth in kitchen_scans.values():
        handles = truth["handles"]
        T = np.array(list(handles.values()))
        for o in result.objects:
            e = float(np.min(np.linalg.norm(T - o.handle.pose.position, axis=1)))  # type: ignore[union-attr]
            tp, fp = (tp + 1, fp) if e <= 0.03 else (tp, fp + 1)
        for p in handles.values():
            errs = [np.linalg.norm(o.handle.pose.position - p) for o in result.objects]  # type: ignore[union-attr]
            found += int(bool(errs) and min(errs) <= 0.03)
            total += 1
    precision, recall = tp / (tp + fp), found / total
    print(
        f"handles: precision {precision:.3f} ({tp}/{tp + fp}), recall {recall:.3f} ({found}/{total})"
    )
    # measured: 29/29 and 29/29 (before the edge-aware specular ROI: 28/28 and 28/29, the
    # fridge's shiny bar missed; before the protrusion/width limits and the line merge:
    # 28/31 and 28/29)
    assert precision >= 0.95
    assert recall >= 0.96
    # kitchen2's fridge bar: shiny, 5 cm from the fridge's edge, seen obliquely from the
    # left end of the run (its hole reaches past the front's edge and met the edge's shadow)
    result, truth = kitchen_scans["kitchen2"]
    fridge = truth["handles"]["fridge"]
    errs = [np.linalg.norm(o.handle.pose.position - fridge) for o in result.objects]  # type: ignore[union-attr]
    assert min(errs) <= 0.03
    # kitchen1: the five reachable handles within 2 cm
    result, truth = kitchen_scans["kitchen1"]
    for n in REACHABLE:
        errs = [
            np.linalg.norm(o.handle.pose.position - truth["handles"][n]) for o in result.objects
        ]  # type: ignore[union-attr]
        assert min(errs) <= 0.02, n


def test_handle_kinds_over_the_seed_kitchens(kitchen_scans) -> None:
    # bar / knob / lever from geometry, every view of a handle combined: a lever stands on
    # one post (seen free at its other end), a bar on two, a knob is short and round
    kinds = {"bar": "bar", "round_bar": "bar", "knob": "knob", "lever": "lever"}
    right, wrong = 0, []
    for name, (result, truth) in kitchen_scans.items():
        for o in result.objects:
            for obj_name, p in truth["handles"].items():
                if np.linalg.norm(o.handle.pose.position - p) <= 0.03:  # type: ignore[union-attr]
                    want = kinds[truth["objects"][obj_name].handle.kind]
                    if o.handle.kind == want:
                        right += 1
                    else:
                        wrong.append((name, obj_name, o.handle.kind, want))
    print(f"handle kinds right: {right} / {right + len(wrong)}", wrong)
    # measured: 29 / 29 (the three levers among them; before: 25 / 28, levers called bars);
    # kitchen5's upper left bar, seen in one scan frame at 2.3 m, is called a lever from
    # that frame alone: the frames looking at the upper run are more views of it
    assert right >= 10 and not wrong, wrong


# --- the reconstruction hook with simulator frames ------------------------------------------


def test_part_recorder_reconstructs_a_drawer_from_replay_observations() -> None:
    # The replay's own Observation type and the robot's frames go straight into the recorder;
    # the drawer is moved by the simulator here (evaluation side), the gripper pose is the
    # true handle pose, as forward kinematics would give it while holding the handle.
    from robot_iface.robot import JointState
    from robot_iface.skills._replay import Observation

    obj = "kitchen1/drawer_top_left"
    with SimRobot(SimConfig(kitchen="kitchen1", seed=0)) as r:
        r.reset_base(BasePose(0.6, 1.75, np.pi / 2))
        r.point_head(np.array([0.6, 2.7, 0.7]))
        recorder = mapping.PartRecorder(every=2)
        joints = JointState(np.zeros(7), np.zeros(7), np.zeros(7))
        qs = np.linspace(0.0, 0.3, 15)
        for i, q in enumerate(qs):
            r.world.set_opening(obj, float(q))
            X_world_gripper = r.world.handle_pose(obj)
            hook = recorder.hook(r.capture)
            hook(Observation(i, float(q), joints, X_world_gripper, float(i)))
    assert recorder.n_clouds == 8
    result = recorder.reconstruct()
    part = result.part.points_object  # grasp frame: x out of the front, y along the handle
    print(
        f"{result.part.point_count} part points, bbox {np.round(result.part.bbox_min, 3)} "
        f"{np.round(result.part.bbox_max, 3)}"
    )
    # the front's surface lies 4 cm behind the handle's grasp centre (standoff)
    front = part[np.abs(part[:, 0] + 0.04) < 0.015]
    assert len(front) >= 50
    # drawer_top_left: front 0.6 x 0.14 m (minus 2 x 2 mm gaps); the handle is centred
    width = float(np.ptp(front[:, 1]))
    height = float(np.ptp(front[:, 2]))
    print(f"front in the part frame: {width:.3f} x {height:.3f} m")
    assert abs(width - 0.596) <= 0.04
    assert abs(height - 0.136) <= 0.04
    assert abs(float(np.mean(front[:, 1]))) <= 0.03
    # nothing static (counter, wall, the drawer below) survives: all within the drawer's box
    assert np.all(part[:, 0] <= 0.06) and np.all(part[:, 0] >= -0.62)
    assert np.all(np.abs(part[:, 1]) <= 0.33)
    assert np.all(np.abs(part[:, 2]) <= 0.12)


# --- looking again for a handle the robot's own torso hides ------------------------------------


class _LookRobot:
    """Just the ``Robot`` calls :func:`look_for_handle` makes; the handle is seen only with
    the torso at ``visible_below_m`` or lower, or from ``visible_from_m`` away."""

    def __init__(self, visible_below_m: float, visible_from_m: float = 9.0) -> None:
        self.torso, self.base = 0.2, BasePose(0.0, 0.0, 0.0)
        self.visible_below_m, self.visible_from_m = visible_below_m, visible_from_m
        self.log: list[str] = []

    def torso_height(self) -> float:
        return self.torso

    def set_torso_height(self, h: float) -> None:
        self.log.append(f"torso {h:.2f}")
        self.torso = max(0.0, h)

    def base_pose(self) -> BasePose:
        return self.base

    def move_base(self, target: BasePose, *, timeout_s: float = 30.0) -> bool:
        self.log.append(f"base {target.x:.2f} {target.y:.2f}")
        self.base = target
        return True

    def point_head(self, target: np.ndarray) -> None:
        self.log.append("head")

    def capture(self) -> dict[str, float]:
        self.log.append("capture")
        return {"torso": self.torso, "distance": float(np.hypot(self.base.x - 1.0, self.base.y))}


def _at_origin(b: BasePose) -> bool:
    return bool(np.allclose(b.as_array(), 0.0))


def _detection_at(p: np.ndarray) -> mapping.HandleDetection:
    front = mapping.ScenePlane.from_polygon(
        "front", (-1.0, 0.0, 0.0), [(1.0, -0.3, 0.1), (1.0, 0.3, 0.1), (1.0, 0.3, 0.5)], 100
    )
    M = np.eye(4)
    M[:3, :3] = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
    M[:3, 3] = p
    return mapping.HandleDetection(
        Pose.from_matrix(M), "bar", 0.16, 0.014, False, 1.0, np.zeros((0, 3)), front
    )


def _detector(robot: _LookRobot, handle: np.ndarray):  # type: ignore[no-untyped-def]
    decoy = _detection_at(handle + np.array([0.0, 0.0, 0.3]))  # the drawer above

    def detect(frame: dict[str, float]) -> list[mapping.HandleDetection]:
        seen = frame["torso"] <= robot.visible_below_m or frame["distance"] >= robot.visible_from_m
        return [decoy, _detection_at(handle + 0.01)] if seen else [decoy]

    return detect


def test_look_for_handle_lowers_the_torso_and_puts_it_back() -> None:
    handle = np.array([1.0, 0.0, 0.38])
    robot = _LookRobot(visible_below_m=0.05)
    view = look_for_handle(robot, handle, _detector(robot, handle))  # type: ignore[arg-type]
    assert view.view == "torso lowered" and view.views_tried == 2
    assert view.chosen is not None
    assert np.linalg.norm(view.chosen.position - handle) < 0.02
    assert robot.torso == 0.2 and _at_origin(robot.base)
    assert robot.log == ["head", "capture", "torso 0.00", "head", "capture", "torso 0.20"]


def test_look_for_handle_backs_off_then_drives_back() -> None:
    handle = np.array([1.0, 0.0, 0.38])
    robot = _LookRobot(visible_below_m=-1.0, visible_from_m=1.25)
    view = look_for_handle(robot, handle, _detector(robot, handle))  # type: ignore[arg-type]
    assert view.view == "backed off" and view.views_tried == 3
    assert view.chosen is not None
    assert "base -0.30 0.00" in robot.log  # straight away from the handle
    assert _at_origin(robot.base) and robot.torso == 0.2


def test_look_for_handle_seen_at_once_takes_one_frame_and_a_miss_returns_the_first() -> None:
    handle = np.array([1.0, 0.0, 0.38])
    robot = _LookRobot(visible_below_m=0.3)
    view = look_for_handle(robot, handle, _detector(robot, handle))  # type: ignore[arg-type]
    assert view.view == "as placed" and view.views_tried == 1 and robot.log == ["head", "capture"]
    blind = _LookRobot(visible_below_m=-1.0)
    miss = look_for_handle(blind, handle, _detector(blind, handle))  # type: ignore[arg-type]
    assert miss.chosen is None and miss.view == "as placed" and miss.views_tried == 3
    assert miss.frame["torso"] == 0.2 and len(miss.detections) == 1
    assert _at_origin(blind.base) and blind.torso == 0.2
    with pytest.raises(InvalidInputError, match="finite"):
        look_for_handle(blind, [np.nan, 0, 0], _detector(blind, handle))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kitchen", "obj"), [("kitchen1", "drawer_bottom_left"), ("kitchen5", "drawer_heavy")]
)
def test_a_low_drawer_handle_hidden_by_the_torso_is_found_from_a_lower_head(
    kitchen: str, obj: str
) -> None:
    """1 m in front of a low drawer (handle at 0.38 m) the torso's top edge hides the handle:
    one frame finds only the drawers above; the torso lowered finds it (cabinets protocol's
    misses: kitchen1/drawer_bottom_left, kitchen5/drawer_heavy)."""
    from robot_iface.eval._fronts import refine_front
    from robot_iface.eval._handles import grid_base_pose

    with SimRobot(SimConfig(kitchen=kitchen, seed=3)) as r:
        priors = r.world.prior_map()
        prior = next(o for o in priors if o.object_id == f"{kitchen}/{obj}")
        true = r.world.handle_pose(prior.object_id).position
        r.reset_base(BasePose(*grid_base_pose(prior.X_world_handle, 1.0, 0.0)))
        start, torso = r.base_pose(), r.torso_height()

        def detect(frame: RGBDFrame) -> list[mapping.HandleDetection]:
            pts = frame.point_cloud()
            fronts = [refine_front(p.X_world_object, p.size, pts) for p in priors]
            K = frame.intrinsics.matrix()
            return mapping.detect_handles(frame.depth_m, frame.rgb, K, frame.X_world_camera, fronts)

        r.point_head(prior.X_world_handle.position)
        once = detect(r.capture())
        assert min(np.linalg.norm(d.position - true) for d in once) > 0.15  # hidden
        view = look_for_handle(r, prior.X_world_handle.position, detect)
        assert view.chosen is not None and view.view == "torso lowered"
        assert np.linalg.norm(view.chosen.position - true) < 0.03
        assert abs(r.torso_height() - torso) < 1e-3
        assert np.hypot(r.base_pose().x - start.x, r.base_pose().y - start.y) < 1e-6


# --- fronts cut by the views: which side, and the front that continues them ---------------


def _front(x0: float, x1: float, z0: float, z1: float, y: float = 3.0) -> mapping.FrontPlane:
    """A front on the plane {y = const} facing -y (its plane frame's +y is world +x)."""
    poly = [(x0, y, z0), (x1, y, z0), (x1, y, z1), (x0, y, z1)]
    plane = mapping.ScenePlane.from_polygon("front", (0.0, -1.0, 0.0), poly, 100)
    return plane.with_kind("front")  # type: ignore[return-value]


def _wall_frame(x: float, depth_m: float = 1.5, nearer_from_u: int = 640) -> RGBDFrame:
    """A camera at (x, 3 - depth_m, 0.75) looking along +y at the plane y = 3 (something
    30 cm nearer from image column ``nearer_from_u`` on)."""
    from robot_iface.robot import CameraIntrinsics

    k = CameraIntrinsics(width=640, height=480, fx=525.0, fy=525.0, cx=319.5, cy=239.5)
    M = np.eye(4)
    M[:3, :3] = np.column_stack([(1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0)])
    M[:3, 3] = (x, 3.0 - depth_m, 0.75)
    depth = np.full((480, 640), depth_m, dtype=np.float32)
    depth[:, nearer_from_u:] = depth_m - 0.3
    return RGBDFrame(np.zeros((480, 640, 3), np.uint8), depth, k, Pose.from_matrix(M))


def test_a_side_no_frame_saw_beyond_is_cut() -> None:
    from robot_iface.skills._scan import _unseen_beyond

    front = _front(0.0, 1.0, 0.5, 1.0)
    # from x = 0.5 the view spans x -0.41 .. 1.41 at the plane: both ends seen beyond
    centred = [_wall_frame(0.5)]
    assert not any(_unseen_beyond(front, centred, s) for s in ("low", "high", "top"))
    # from x = 1.3 it starts at x = 0.39: nothing seen beyond the low (-x) end
    right = [_wall_frame(1.3)]
    assert _unseen_beyond(front, right, "low") and not _unseen_beyond(front, right, "high")
    # ... unless another frame saw it
    assert not _unseen_beyond(front, [*right, _wall_frame(0.5)], "low")
    # something nearer hides the plane beyond the high end: not seen there either
    hidden = _wall_frame(0.5, nearer_from_u=320 + int(525 * 0.5 / 1.5))  # from x = 1.0 on
    assert _unseen_beyond(front, [hidden], "high")
    assert not _unseen_beyond(front, [hidden], "low")


def test_the_front_continuing_a_cut_one_is_the_widest_on_its_plane() -> None:
    from robot_iface.skills._scan import _wider_front

    cut = _front(0.5, 1.0, 0.5, 1.0)
    whole = _front(0.5, 1.6, 0.5, 1.0)
    got = _wider_front(cut, [_front(0.5, 1.2, 0.5, 1.0), whole], low=False, high=True)
    assert got is whole
    # not on the plane, reaching too far on the side not cut, too low, too short: none
    others = [
        _front(0.5, 1.6, 0.5, 1.0, y=2.95),
        _front(0.2, 1.6, 0.5, 1.0),
        _front(0.5, 1.6, 0.3, 1.0),
        _front(0.5, 1.03, 0.5, 1.0),
    ]
    assert _wider_front(cut, others, low=False, high=True) is None
    # two pieces one above the other, split inside the cut front's height, are one front
    pieces = [_front(0.5, 1.6, 0.5, 0.74), _front(0.5, 1.6, 0.76, 1.0)]
    stacked = _wider_front(cut, pieces, low=False, high=True)
    assert stacked is not None
    np.testing.assert_allclose(stacked.extent, (1.1, 0.5), atol=1e-9)
    # cut at the top too: the continuing front may be taller
    tall = _front(0.5, 1.6, 0.5, 1.3)
    assert _wider_front(cut, [tall], low=False, high=True, top=True) is tall
    assert _wider_front(cut, [tall], low=False, high=True) is None


# --- door candidates and teach-once recall in the simulated kitchens ------------------------


def _click(frame: RGBDFrame, p_world: np.ndarray) -> np.ndarray:
    """The operator's click on a handle: the pixel where it appears, back to a 3D point (the
    robot side: its depth, or the door plane behind it without one)."""
    K = frame.intrinsics.matrix()
    cam = frame.X_world_camera.inverse().transform_points(np.asarray(p_world)[None])[0]
    u, v = K[0, 0] * cam[0] / cam[2] + K[0, 2], K[1, 1] * cam[1] / cam[2] + K[1, 2]
    return mapping.pixel_to_point(u, v, frame.depth_m, K, frame.X_world_camera)


def _teach_view(kitchen: str, obj: str, side_m: float = 0.0, distance_m: float = 1.2):
    """One frame 1.2 m in front of a door (``side_m`` to its right), the door's candidates
    and the click on its handle; the simulator places the robot (evaluation side)."""
    with SimRobot(SimConfig(kitchen=kitchen, seed=0)) as r:
        spec = next(o for o in r.world.kitchen.objects if o.name == obj)
        X = spec.X_world_object()
        R = X.rotation_matrix()
        base = X.position + distance_m * R[:, 0] + side_m * R[:, 1]
        yaw = float(np.arctan2(-R[1, 0], -R[0, 0]))
        r.reset_base(BasePose(float(base[0]), float(base[1]), yaw))
        r.point_head(X.position)
        frame = r.capture()
        handle = r.world.handle_pose(f"{kitchen}/{obj}").position
    K = frame.intrinsics.matrix()
    cands = mapping.detect_door_candidates(frame.depth_m, frame.rgb, K, frame.X_world_camera)
    return cands, _click(frame, handle), X


def test_taught_door_recalled_from_the_side_and_moved_and_turned() -> None:
    # taught in kitchen1 (cabinet_door_middle, 0.6 x 0.76 m, bar 0.24 / 0.22 off centre)
    cands, click, _ = _teach_view("kitchen1", "cabinet_door_middle")
    around = [c for c in cands if c.contains(click, margin_m=0.03)]
    assert around
    taught = mapping.door_features(max(around, key=lambda c: c.width_m * c.height_m), click)
    print("taught", taught)
    # a door of another size stored as well (0.45 m wide, as kitchen2's): never the answer
    other = mapping.DoorFeatures(0.76, 0.45, 0.48, 0.17, 0.2)
    stored = {"taught": taught, "other": other}
    results = {}
    # from 30 cm to the side (and 1.5 m back: from 1.2 m the body hides the door's lower
    # part and no rectangle closes); the same door design in kitchen4: moved 1.5 m, turned
    # 90 degrees about the vertical, in another kitchen
    for name, view in (
        ("side", ("kitchen1", "cabinet_door_middle", 0.3, 1.5)),
        ("moved", ("kitchen4", "door_left_hinged", 0.0)),
    ):
        c, p, _ = _teach_view(*view)
        got = mapping.recall(c, p, stored)
        results[name] = got
        print(name, got.door_id, round(got.similarity, 3), got.features)
        assert got.door_id == "taught", name
        assert got.similarity >= 0.22, name  # measured 0.24-0.25 (identical: 0.25)
        seen = (got.features.door_width, got.features.handle_offset_y)
        assert np.allclose(seen, (taught.door_width, taught.handle_offset_y), atol=0.03), name
    # the other door alone is not recalled
    c, p, _ = _teach_view("kitchen4", "door_left_hinged")
    with pytest.raises(NotFoundError):
        mapping.recall(c, p, {"other": other})


@pytest.mark.parametrize(("kitchen", "obj", "q"), [("kitchen1", "drawer_middle_left", 0.25)])
def test_a_pulled_out_drawer_front_is_a_candidate(kitchen: str, obj: str, q: float) -> None:
    with SimRobot(SimConfig(kitchen=kitchen, seed=0)) as r:
        spec = next(o for o in r.world.kitchen.objects if o.name == obj)
        r.world.set_opening(f"{kitchen}/{obj}", q)
        X = spec.X_world_object()
        R = X.rotation_matrix()
        true = X.position + q * R[:, 0]  # the front's centre, pulled out along its normal
        base = true + 1.3 * R[:, 0]
        r.reset_base(
            BasePose(float(base[0]), float(base[1]), float(np.arctan2(-R[1, 0], -R[0, 0])))
        )
        r.point_head(true)
        frame = r.capture()
    K = frame.intrinsics.matrix()
    cands = mapping.detect_door_candidates(frame.depth_m, frame.rgb, K, frame.X_world_camera)
    facing = [c for c in cands if float(c.X_world_door.rotation_matrix()[:, 0] @ R[:, 0]) > 0.99]
    assert facing
    best = min(facing, key=lambda c: float(np.linalg.norm(c.X_world_door.position - true)))
    err = float(np.linalg.norm(best.X_world_door.position - true))
    print(f"{obj} out {q} m: centre error {err:.3f} m, {best.width_m:.3f} x {best.height_m:.3f}")
    assert err <= 0.03
    assert abs(best.width_m - spec.width_m) <= 0.03
    assert abs(best.height_m - spec.height_m) <= 0.03


# --- reconstruction precision and recall per object kind, simulator frames -----------------

RECONSTRUCTION_CASES = {
    # kind: (score_reconstruction arguments, least precision, least recall); measured in
    # docs/perception.md (1.00 / 0.39, 0.97 / 0.88, 0.91 / 0.95, 0.97 / 0.60)
    "drawer": ({"kitchen": "kitchen1", "name": "drawer_top_left", "q_max": 0.3}, 0.95, 0.3),
    "cabinet_door": (
        {"kitchen": "kitchen1", "name": "cabinet_door_middle", "q_max": 1.2, "side_m": -0.5},
        0.93,
        0.8,
    ),
    "dishwasher": ({"kitchen": "kitchen1", "name": "dishwasher", "q_max": 1.2}, 0.87, 0.9),
    "fridge": (
        {"kitchen": "kitchen2", "name": "fridge", "q_max": 1.2, "distance_m": 1.8, "side_m": -0.5},
        0.93,
        0.5,
    ),
}
LOOK_OUT_M = {"drawer": 0.0, "cabinet_door": 0.25, "dishwasher": 0.2, "fridge": 0.3}


@pytest.mark.parametrize("kind", sorted(RECONSTRUCTION_CASES))
def test_reconstruction_precision_and_recall_per_object_kind(kind: str) -> None:
    from robot_iface.eval._reconstruction import score_reconstruction

    args, min_precision, min_recall = RECONSTRUCTION_CASES[kind]
    s = score_reconstruction(**args, look_at_m=LOOK_OUT_M[kind])  # type: ignore[arg-type]
    print(f"{kind}: precision {s.precision:.3f} recall {s.recall:.3f} ({s.n_points} points)")
    assert s.n_clouds == 12
    assert s.precision >= min_precision
    assert s.recall >= min_recall


def test_part_score_counts_points_near_the_truth() -> None:
    from robot_iface.eval._reconstruction import score_part

    gen = np.random.default_rng(5)
    truth = gen.uniform(0.0, 0.3, (4000, 3)) * np.array([1.0, 1.0, 0.0])  # a square face
    half = truth[truth[:, 0] < 0.15]
    stray = np.array([[0.1, 0.1, 0.2]] * len(half))  # 20 cm off the face
    precision, recall = score_part(np.vstack([half, stray]), truth)
    assert abs(precision - 0.5) < 1e-9
    assert 0.45 < recall < 0.6  # half the face (and the voxels just beyond its half)
    assert score_part(np.zeros((0, 3)), truth) == (0.0, 0.0)


def test_the_scan_replaces_the_spec_written_prior_the_skills_start_from() -> None:
    # a fresh world: the module's robot has been moved and its doors opened by other tests
    with SimRobot(SimConfig(kitchen="kitchen1", seed=0)) as robot:
        _replace_prior(robot)


def _replace_prior(robot: SimRobot) -> None:
    from robot_iface.service._sim import DATA, entity_safe, write_sim_prior
    from robot_iface.tasks import _object_prior

    smap = SemanticMap.open("memory:")
    kitchen = str(DATA[entity_safe("kitchen1")])
    assert write_sim_prior(smap, robot.world.prior_map(), kitchen="kitchen1") == 6
    spec_iris = {o.iri for o in smap.list_objects(kitchen=kitchen)}
    result = scan_room(robot, smap, kitchen, replace_prior=True)
    left = {o.iri for o in smap.list_objects(kitchen=kitchen)}
    assert left == {o.record.iri for o in result.objects}
    assert not left & spec_iris and smap.validate() == []
    # a skill's prior of a scanned object comes from the scan: the drawer's handle
    true = robot.world.handle_pose("kitchen1/drawer_top_left").position
    obj = min(result.objects, key=lambda o: float(np.linalg.norm(o.handle.pose.position - true)))  # type: ignore[union-attr]
    prior, handle = _object_prior(smap, obj.record.iri)
    assert prior.kind == "drawer" and handle.iri == obj.handle.iri
    assert np.linalg.norm(prior.X_world_handle.position - true) <= 0.02
    # without replace_prior the spec-written objects stay beside the scanned ones
    again = SemanticMap.open("memory:")
    write_sim_prior(again, robot.world.prior_map(), kitchen="kitchen1")
    scan_room(robot, again, kitchen)
    assert spec_iris <= {o.iri for o in again.list_objects(kitchen=kitchen)}
