"""Exploring unknown objects in the simulator succeeds: the right model, accurately, far enough.

Each test starts the robot 1 m in front of the object's prior handle pose (the prior map has
centimetres of error), runs ``explore_object`` up to the learned model (``learn_only``:
grasp, open while learning, re-placing the base at the arm's workspace limit) and asserts
success against the seed's bar: a drawer opened further than 0.4 m, a door more than 60
degrees, the learned model of the true kind with its radius (doors) or stroke (drawers)
within 3 % of the truth. Ground truth (``robot.world``) is read here only, to judge.
Deterministic: fixed world seeds, seeded generators.

The left-hinged door, the fridge, the dishwasher and the door finished after a base
re-placement are in ``test_explore_doors.py`` (same trials, same bar).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from articulation import Pose
from robot_iface.robot import BasePose
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.skills import (
    Box,
    CollisionWorld,
    ReachabilityMap,
    load_or_build_reachability_map,
    scan_points,
)
from robot_iface.skills._episode import (
    EpisodeConfig,
    ExploreOutcome,
    ObjectPrior,
    explore_object,
)

pytestmark = [pytest.mark.sim, pytest.mark.slow]

DRAWER_BAR_M = 0.4
DOOR_BAR_RAD = math.radians(60.0)


class Recording:
    """Forwards a ``SimRobot`` and samples one object's true opening every few steps."""

    def __init__(self, robot: SimRobot, object_id: str) -> None:
        self._robot = robot
        self._object = object_id
        self._n = 0
        self.max_opening = robot.world.opening(object_id)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._robot, name)

    def step(self, dt_s: float) -> None:
        self._robot.step(dt_s)
        self._n += 1
        if self._n % 5 == 0:
            self.max_opening = max(self.max_opening, self._robot.world.opening(self._object))


@pytest.fixture(scope="module")
def rmap() -> ReachabilityMap:
    with SimRobot(SimConfig(kitchen="kitchen1", seed=0, renderer="tiny")) as robot:
        return load_or_build_reachability_map(robot)


class Trial:
    """One object explored from the eval's start pose, with what the truth says."""

    def __init__(self, kitchen: str, name: str, seed: int) -> None:
        self.robot = SimRobot(SimConfig(kitchen=kitchen, seed=seed, renderer="tiny"))
        self.object_id = f"{kitchen}/{name}"
        priors = self.robot.world.prior_map()
        p = next(o for o in priors if o.object_id == self.object_id)
        self.prior = ObjectPrior(p.object_id, p.kind, p.X_world_object, p.size, p.X_world_handle)
        boxes = []
        for o in priors:  # the kitchen as the map knows it: a box behind each front
            w, h, d = o.size
            X = o.X_world_object @ Pose(np.array([-d / 2 - 0.01, 0.0, 0.0]))
            boxes.append(Box(X, np.array([d / 2, w / 2, h / 2]), name=o.object_id))
        normal = p.X_world_handle.rotation_matrix()[:, 0]
        pos = p.X_world_handle.position + normal
        yaw = float(np.arctan2(-normal[1], -normal[0]))
        self.robot.reset_base(BasePose(float(pos[0]), float(pos[1]), yaw))
        # and as the robot sees it: a head scan (walls, counters)
        self.world = CollisionWorld(boxes, scan_points(self.robot))
        self.truth = self.robot.world.ground_truth(self.object_id)
        self.q0 = self.robot.world.opening(self.object_id)
        self.rec = Recording(self.robot, self.object_id)

    def explore(self, rmap: ReachabilityMap, config: EpisodeConfig | None = None) -> ExploreOutcome:
        cfg = config or EpisodeConfig(learn_only=True)
        self.q_home = self.robot.arm_state().positions.copy()
        self.torso0 = self.robot.torso_height()
        return explore_object(
            self.rec,  # type: ignore[arg-type]
            self.prior,
            rmap=rmap,
            world=self.world,
            rng=np.random.default_rng(0),
            config=cfg,
        )

    @property
    def reached(self) -> float:
        """The true opening reached (max over the exploration), metres or radians."""
        return self.rec.max_opening - self.q0

    def assert_safe(self) -> None:
        r = self.robot
        assert r.gripper_width() > 0.07  # gripper open
        # arm retracted (shoulder and elbow home; the wrist may lag), hand clear of the part
        q = r.arm_state().positions
        assert np.max(np.abs(q[:4] - self.q_home[:4])) < 0.15, q
        hand = (r.base_pose().as_pose() @ r.forward_kinematics()).position
        handle = r.world.handle_pose(self.object_id).position
        assert np.linalg.norm(hand - handle) > 0.15
        assert np.linalg.norm(r.arm_state().velocities) < 0.2  # still
        assert abs(r.torso_height() - self.torso0) < 0.01  # torso back where it was

    def assert_learned(self, out: ExploreOutcome) -> None:
        """Right model, within 3 % of the true radius / stroke, beyond the seed's bar."""
        ph = out.phases[0]
        assert ph.name == "explore" and out.succeeded, (ph.failure, ph.detail)
        assert out.selection is not None
        model = out.selection.best
        assert model.kind == self.truth.joint_type, model.kind
        traj = out.trajectory
        if model.kind == "revolute":
            a = np.asarray(self.truth.axis_point_world)
            u = np.asarray(self.truth.axis_direction_world)
            r0 = traj[0, :3] - a
            true_radius = float(np.linalg.norm(r0 - (r0 @ u) * u))
            radius = float(model.parameters()["radius"])
            assert abs(radius - true_radius) <= 0.03 * true_radius, (radius, true_radius)
            assert self.reached > DOOR_BAR_RAD, math.degrees(self.reached)
        else:
            assert out.q_open is not None and out.q_closed is not None
            stroke = abs(out.q_open - out.q_closed)
            assert abs(stroke - self.reached) <= 0.03 * self.reached, (stroke, self.reached)
            assert self.reached > DRAWER_BAR_M, self.reached
        self.assert_safe()

    def close(self) -> None:
        self.robot.close()


@pytest.fixture
def trial(request: pytest.FixtureRequest) -> Iterator[Trial]:
    kitchen, name, seed = request.param
    t = Trial(kitchen, name, seed)
    yield t
    t.close()


@pytest.mark.parametrize(
    "trial",
    [
        ("kitchen1", "drawer_top_left", 0),
        ("kitchen2", "door_right_hinged", 0),
    ],
    indirect=True,
    ids=["drawer", "right_door"],
)
def test_explored_right_accurately_and_far_enough(trial: Trial, rmap: ReachabilityMap) -> None:
    out = trial.explore(rmap)
    trial.assert_learned(out)


@pytest.mark.parametrize("trial", [("kitchen3", "drawer_heavy", 0)], indirect=True)
def test_heavy_drawer_is_too_heavy_and_left_safely(trial: Trial, rmap: ReachabilityMap) -> None:
    out = trial.explore(rmap)
    assert not out.succeeded
    assert out.failure is not None and out.failure.value == "too_heavy_at_start"
    assert trial.reached < 0.01
    trial.assert_safe()
