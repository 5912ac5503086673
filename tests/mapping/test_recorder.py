"""PartRecorder: the replay observation hook records frames; the part is reconstructed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.spatial import cKDTree

from articulation import Pose
from articulation.errors import DegenerateDataError, InvalidInputError
from mapping import LinkBox, LinkSphere, PartRecorder
from tests.mapping.synthetic import Box, kitchen, look_at, render
from tests.mapping.test_reconstruct import drawer_gripper

EYE, TARGET = (1.35, -0.3, 1.45), (2.4, -0.85, 0.45)


@dataclass(frozen=True)
class FakeObservation:
    """The replay's Observation (index, configuration, X_world_gripper, ...)."""

    index: int
    configuration: float
    X_world_gripper: Pose
    stamp_s: float


@dataclass(frozen=True)
class FakeIntrinsics:
    K: np.ndarray

    def matrix(self) -> np.ndarray:
        return self.K


@dataclass(frozen=True)
class FakeFrame:
    """The robot's RGBDFrame (depth_m, intrinsics, X_world_camera)."""

    depth_m: np.ndarray
    intrinsics: FakeIntrinsics
    X_world_camera: Pose


class FakeReplay:
    """Pulls the synthetic drawer out step by step and calls the hook, like follow_model."""

    def __init__(self, qs: np.ndarray, seed: int) -> None:
        self.qs = qs
        self.q = 0.0
        self.gen = np.random.default_rng(seed)
        self.captures = 0
        self.truth: list[np.ndarray] = []  # visible drawer points per capture, grasp frame

    def capture(self) -> FakeFrame:
        self.captures += 1
        scene = kitchen(drawer_open=self.q)
        Xg = drawer_gripper(self.q)
        scene.boxes.append(self.arm(Xg))
        f = render(scene, look_at(EYE, TARGET), rng=self.gen)
        ids = [i for i, b in enumerate(scene.boxes) if b.label == "drawer_1"]
        mask = np.isin(f.label, ids) & np.isfinite(f.depth)
        v, u = np.nonzero(mask)
        z = f.depth[v, u]
        cam = np.column_stack([(u - f.K[0, 2]) * z / f.K[0, 0], (v - f.K[1, 2]) * z / f.K[1, 1], z])
        self.truth.append(Xg.inverse().transform_points(f.X_world_camera.transform_points(cam)))
        return FakeFrame(f.depth, FakeIntrinsics(f.K), f.X_world_camera)

    @staticmethod
    def arm(Xg: Pose) -> Box:
        return Box(Xg @ Pose((0.16, 0.0, 0.07)), np.array([0.12, 0.03, 0.03]), (40, 40, 40), "arm")

    def run(self, hook) -> None:
        for i, q in enumerate(self.qs):
            self.q = float(q)
            hook(FakeObservation(i, float(q), drawer_gripper(float(q)), 0.1 * i))


def arm_shapes(obs: FakeObservation) -> list[LinkBox | LinkSphere]:
    arm = FakeReplay.arm(obs.X_world_gripper)
    return [LinkBox(arm.X_world_box, arm.half), LinkSphere(obs.X_world_gripper.position, 0.05)]


@pytest.fixture(scope="module")
def recorded() -> tuple[PartRecorder, FakeReplay]:
    qs = np.linspace(0.0, 0.33, 23)  # 23 replay steps, every 2nd recorded -> 12 clouds
    replay = FakeReplay(qs, 61)
    recorder = PartRecorder(every=2, link_shapes=arm_shapes)
    replay.run(recorder.hook(replay.capture))
    return recorder, replay


def test_the_hook_captures_only_the_wanted_steps(
    recorded: tuple[PartRecorder, FakeReplay],
) -> None:
    recorder, replay = recorded
    assert recorder.n_clouds == replay.captures == 12
    assert recorder.indices == tuple(range(0, 23, 2))
    assert len(recorder.gripper_poses()) == 12
    assert all(not c.flags.writeable for c in recorder.clouds_world())


def test_the_recorded_drawer_is_reconstructed_in_the_part_frame(
    recorded: tuple[PartRecorder, FakeReplay],
) -> None:
    recorder, replay = recorded
    result = recorder.reconstruct()
    part = result.part
    truth = np.concatenate(replay.truth)
    d, _ = cKDTree(truth).query(part.points_object, k=1)
    precision = float(np.mean(d < 0.015))
    print(f"drawer: {part.point_count} points, precision {precision:.3f}, n_self {result.n_self}")
    assert precision >= 0.95
    assert result.n_self > 0  # the arm was removed by the recorded link shapes
    # the front in the grasp frame (x out of the front, y along the drawer's width):
    # the handle stands 3.5 cm out of the front, the front is 0.496 m wide
    front = part.points_object[np.abs(part.points_object[:, 0] + 0.035) < 0.015]
    assert len(front) > 50
    width = float(np.ptp(front[:, 1]))
    assert abs(width - 0.496) <= 0.04, width
    # the whole part lies within the drawer's true extent (front + box), grasp frame
    lo, hi = truth.min(axis=0) - 0.02, truth.max(axis=0) + 0.02
    assert np.all((part.points_object >= lo) & (part.points_object <= hi))


def test_too_few_clouds_and_bad_input_are_refused() -> None:
    recorder = PartRecorder()
    with pytest.raises(DegenerateDataError, match="at least 2"):
        recorder.reconstruct()
    with pytest.raises(InvalidInputError, match="every"):
        PartRecorder(every=0)
    with pytest.raises(InvalidInputError, match="Pose"):
        recorder.record(np.ones((4, 4)), np.eye(3), Pose.identity(), np.zeros(3))  # type: ignore[arg-type]
    obs = FakeObservation(3, 0.0, Pose.identity(), 0.0)
    assert not PartRecorder(every=2).wants(obs)
    full = PartRecorder(max_clouds=2)
    frame = FakeFrame(np.full((4, 4), 1.0, np.float32), FakeIntrinsics(np.eye(3)), Pose.identity())
    for i in range(3):
        full.observe(FakeObservation(i, 0.0, Pose.identity(), 0.0), frame)
    assert full.n_clouds == 2
    full.clear()
    assert full.n_clouds == 0
