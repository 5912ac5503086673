"""Operating a learned door along its model in pieces: re-open from closed past the seed's
bar when no single base pose reaches the whole path, then close it again.

The model is the one an exploration learns (canonical: q = 0 closed, the grasp's circle
about the hinge), written here from the simulator's ground truth (test setup); the skill
(``operate_known_object``) sees only the model, the handle pose when closed, the map's
boxes and a head scan. From the robot's start pose 1 m in front of the door no base pose
reaches the whole path (the leaf sweeps where the base would have to stand): the path is
followed piece by piece, the base re-placed and the leaf re-grasped along the model
between pieces. Success is measured by the ground truth (evaluation only). Deterministic:
fixed world seeds, seeded generators.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from articulation import RevoluteModel
from robot_iface.robot import BasePose
from robot_iface.skills import ReachabilityMap, gripper_pose_for_handle
from robot_iface.skills._episode import EpisodeConfig, ReplayOutcome, operate_known_object
from tests.robot_iface.test_explore_success import DOOR_BAR_RAD, Trial, rmap

__all__ = ["rmap"]  # the module-scoped reachability map fixture, shared

pytestmark = [pytest.mark.sim, pytest.mark.slow]


class _Bases:
    """Forwards a robot and counts the base poses it drives to."""

    def __init__(self, robot: Any) -> None:
        self._robot = robot
        self.moves: list[BasePose] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._robot, name)

    def move_base(self, target: BasePose, *args: Any, **kw: Any) -> bool:
        self.moves.append(target)
        return bool(self._robot.move_base(target, *args, **kw))


def _learned_model(trial: Trial) -> RevoluteModel:
    """The door's model as an exploration learns it (test setup, from the ground truth)."""
    gt = trial.truth
    X_grasp = gripper_pose_for_handle(gt.X_world_handle_closed)
    axis = np.asarray(gt.axis_direction_world, dtype=np.float64)
    p = X_grasp.position - np.asarray(gt.axis_point_world, dtype=np.float64)
    foot = np.asarray(gt.axis_point_world, dtype=np.float64) + axis * float(p @ axis)
    radial = X_grasp.position - foot
    return RevoluteModel(foot, axis, float(np.linalg.norm(radial)), radial, has_orientation=False)


@pytest.fixture
def door() -> Iterator[Trial]:
    t = Trial("kitchen3", "door_right_hinged", 0)
    yield t
    t.close()


def _operate(
    trial: Trial, rmap: ReachabilityMap, robot: Any, q_from: float, q_to: float, name: str
) -> ReplayOutcome:
    gt = trial.truth
    prior = trial.prior.__class__(
        trial.prior.object_id,
        trial.prior.kind,
        trial.prior.X_world_front,
        trial.prior.size,
        gt.X_world_handle_closed,
    )
    return operate_known_object(
        robot,
        _learned_model(trial),
        prior=prior,
        q_closed=0.0,
        q_from=q_from,
        q_to=q_to,
        rmap=rmap,
        world=trial.world,
        rng=np.random.default_rng(0),
        config=EpisodeConfig(),
        name=name,
    )


def test_door_reopened_in_pieces_past_the_bar_then_closed(
    door: Trial, rmap: ReachabilityMap
) -> None:
    robot = _Bases(door.rec)
    q_home = door.robot.arm_state().positions.copy()
    door.q_home, door.torso0 = q_home, door.robot.torso_height()
    out = _operate(door, rmap, robot, 0.0, 1.45, "reopen")
    ph = out.phase
    assert ph.failure is None, (ph.failure, ph.detail)
    opened = door.robot.world.opening(door.object_id) - door.q0
    # more than one base pose: the path was done in pieces
    assert len({(round(b.x, 2), round(b.y, 2)) for b in robot.moves}) >= 2, robot.moves
    assert opened > DOOR_BAR_RAD, math.degrees(opened)
    assert ph.q_reached is not None and abs(ph.q_reached - 1.45) < 0.1, ph.q_reached
    door.assert_safe()

    # and closed again from where it was left: within a few degrees of closed
    out2 = _operate(door, rmap, robot, float(ph.q_reached), 0.0, "close")
    assert out2.phase.failure is None, (out2.phase.failure, out2.phase.detail)
    closed = door.robot.world.opening(door.object_id) - door.q0
    assert abs(closed) < math.radians(4.0), math.degrees(closed)
    door.assert_safe()
