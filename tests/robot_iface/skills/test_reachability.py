"""Reachability map, its disk cache, and inverse reachability (base placement)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from articulation import Pose
from articulation.errors import InvalidInputError
from robot_iface.skills import (
    BasePlacementConfig,
    Box,
    CollisionWorld,
    ReachabilityConfig,
    ReachabilityMap,
    build_reachability_map,
    grasp_orientation,
    load_or_build_reachability_map,
    place_base,
    robot_fingerprint,
    verified_base_poses,
)
from robot_iface.skills import _reachability as reach_mod
from robot_iface.skills._reachability import PathHypothesis, place_base_covering
from tests.robot_iface.fakes import KinematicRobot

SMALL = ReachabilityConfig(samples=20000)


@pytest.fixture(scope="module")
def rmap() -> ReachabilityMap:
    return build_reachability_map(KinematicRobot(), SMALL)


def test_map_scores_agree_with_ik(rmap: ReachabilityMap) -> None:
    robot = KinematicRobot()
    assert np.allclose(rmap.axis_xy, [0.0, 0.0], atol=1e-6)
    assert 0.02 < rmap.reachable_fraction() < 0.95
    gen = np.random.default_rng(3)
    agree = 0
    for _ in range(200):
        pos = np.array([gen.uniform(0.0, 1.2), gen.uniform(-0.8, 0.8), gen.uniform(0.2, 1.6)])
        target = Pose(pos, grasp_orientation(gen.uniform(-1.5, 1.5)).as_quat())
        agree += (rmap.score_poses([target])[0] > 0) == (
            robot.inverse_kinematics(target) is not None
        )
    assert agree >= 170  # sampled map vs exact IK: boundary cells may disagree
    # beyond the arm's reach and outside the grid
    assert rmap.score_poses([Pose((1.15, 0.0, 0.8), grasp_orientation(0.0).as_quat())])[0] == 0
    assert rmap.score_poses([Pose((3.0, 0.0, 0.8))])[0] == 0


TINY = ReachabilityConfig(resolution_m=0.2, yaw_bins=4, samples=500)


def test_cache_hit_and_key_change(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    robot = KinematicRobot()
    builds = {"n": 0}
    real = reach_mod.build_reachability_map

    def counting(*args, **kwargs):
        builds["n"] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(reach_mod, "build_reachability_map", counting)
    a = load_or_build_reachability_map(robot, TINY, cache_dir=tmp_path)
    b = load_or_build_reachability_map(robot, TINY, cache_dir=tmp_path)
    assert builds["n"] == 1 and np.array_equal(a.scores, b.scores) and a.key == b.key
    assert len(list(tmp_path.glob("reach-*.npz"))) == 1
    cfg4 = ReachabilityConfig(resolution_m=0.2, yaw_bins=4, samples=400)
    c = load_or_build_reachability_map(robot, cfg4, cache_dir=tmp_path)
    assert builds["n"] == 2 and c.key != a.key
    # a corrupt cache file is rebuilt, not trusted
    path = next(p for p in tmp_path.glob("reach-*.npz") if a.key in p.name)
    path.write_bytes(b"garbage")
    load_or_build_reachability_map(robot, TINY, cache_dir=tmp_path)
    assert builds["n"] == 3


def test_fingerprint_changes_with_kinematics() -> None:
    a, b = KinematicRobot(), KinematicRobot()
    assert robot_fingerprint(a) == robot_fingerprint(b)

    class Longer(KinematicRobot):
        def forward_kinematics(self, q=None):
            X = super().forward_kinematics(q)
            return Pose(X.position + 0.01, X.quaternion)

    assert robot_fingerprint(Longer()) != robot_fingerprint(a)


def test_place_base_reaches_a_handle_and_avoids_the_cabinet(rmap: ReachabilityMap) -> None:
    robot = KinematicRobot()
    # a cabinet front facing -x at x = 2.0; handle in front of it, approached along +x
    cabinet = Box(Pose((2.3, 0.0, 0.5)), (0.3, 0.4, 0.5), name="cabinet")
    handle = Pose((1.97, 0.1, 0.8), grasp_orientation(0.0).as_quat())
    cands = place_base(
        rmap, [handle], world=CollisionWorld([cabinet]), config=BasePlacementConfig(min_score=0.3)
    )
    assert cands
    for cand in cands:
        assert cabinet.distance([[cand.base.x, cand.base.y, 0.2]])[0] >= 0.33
    verified = verified_base_poses(robot, cands, [handle], max_checks=10, joint_margin_rad=0.0)
    assert verified, "no candidate is reachable by IK"
    best, path = verified[0]
    assert robot.inverse_kinematics(best.base.as_pose().inverse() @ handle) is not None
    assert path.shape == (1, 6)
    # scores are sorted best first
    assert all(a.score >= b.score for a, b in itertools.pairwise(cands))


def test_place_base_for_a_whole_trajectory_and_swept_volume(rmap: ReachabilityMap) -> None:
    robot = KinematicRobot()
    # a drawer pulled out along -x by 0.4 m
    traj = [
        Pose((1.9 - s, 0.0, 0.8), grasp_orientation(0.0).as_quat()) for s in np.linspace(0, 0.4, 9)
    ]
    swept = np.array(
        [[x, y, 0.5] for x in np.linspace(1.5, 2.0, 6) for y in np.linspace(-0.3, 0.3, 5)]
    )
    cands = place_base(
        rmap, traj, swept_points_world=swept, config=BasePlacementConfig(max_candidates=3)
    )
    assert cands
    for cand in cands:
        assert np.min(np.hypot(swept[:, 0] - cand.base.x, swept[:, 1] - cand.base.y)) >= 0.33 - 1e-9
    verified = verified_base_poses(robot, cands, traj, joint_margin_rad=0.0)
    assert verified
    assert verified[0][1].shape == (len(traj), 6)


def test_place_base_none_when_target_is_out_of_reach_of_every_free_spot(
    rmap: ReachabilityMap,
) -> None:
    # the handle sits at 3 m height: nothing reaches it
    high = Pose((2.0, 0.0, 3.0), grasp_orientation(0.0).as_quat())
    assert place_base(rmap, [high]) == []
    with pytest.raises(InvalidInputError):
        place_base(rmap, [])


def test_map_round_trip(tmp_path: Path, rmap: ReachabilityMap) -> None:
    rmap.save(tmp_path / "m.npz")
    back = ReachabilityMap.load(tmp_path / "m.npz")
    assert back.key == rmap.key and np.array_equal(back.scores, rmap.scores)
    assert back.config == rmap.config


def test_place_base_covering_scores_each_hypothesis_and_clears_the_likely_one(
    rmap: ReachabilityMap,
) -> None:
    robot = KinematicRobot()
    grasp = Pose((1.9, 0.0, 0.8), grasp_orientation(0.0).as_quat())
    pre = Pose((1.78, 0.0, 0.8), grasp_orientation(0.0).as_quat())
    # likely: a drawer pulled 0.4 m along -x; unlikely: a path climbing out of reach
    pulled = tuple(
        Pose((1.9 - s, 0.0, 0.8), grasp_orientation(0.0).as_quat()) for s in np.linspace(0, 0.4, 6)
    )
    climb = tuple(
        Pose((1.9, 0.0, 0.8 + s), grasp_orientation(0.0).as_quat()) for s in np.linspace(0, 2, 6)
    )
    swept = np.array(
        [[x, y, 0.5] for x in np.linspace(1.5, 2.0, 6) for y in np.linspace(-0.3, 0.3, 5)]
    )
    hyps = [
        PathHypothesis("drawer", 0.7, pulled, swept),
        PathHypothesis("climb", 0.3, climb, np.zeros((0, 3)), keep_clear=False),
    ]
    cands = place_base_covering(
        robot, rmap, hyps, [pre, grasp], joint_margin_rad=0.0, bound_slack=-1.0, max_checks=4
    )
    assert cands
    best = cands[0]
    assert best.coverage[0] == pytest.approx(1.0)
    assert best.coverage[1] < 0.7  # the arm cannot climb 2 m
    assert best.score == pytest.approx(0.7 * best.coverage[0] + 0.3 * best.coverage[1])
    assert all(a.score >= b.score for a, b in itertools.pairwise(cands))
    assert np.min(np.hypot(swept[:, 0] - best.base.x, swept[:, 1] - best.base.y)) >= 0.33 - 1e-9
    assert best.joints.shape == (2, 6)
    X_bw = best.base.as_pose().inverse()
    assert robot.forward_kinematics(best.joints[1]).isclose(
        X_bw @ grasp, atol_m=2e-3, atol_rad=0.02
    )
    with pytest.raises(InvalidInputError):
        place_base_covering(robot, rmap, hyps, [])
    with pytest.raises(InvalidInputError):
        PathHypothesis("empty", 1.0, (), np.zeros((0, 3)))


def test_place_base_covering_with_a_torso_lift(rmap: ReachabilityMap) -> None:
    # a handle too high for the arm at its torso height, reachable with the torso lifted
    robot = KinematicRobot()
    high = 0.8 + 1.5
    grasp = Pose((1.9, 0.0, high), grasp_orientation(0.0).as_quat())
    pre = Pose((1.78, 0.0, high), grasp_orientation(0.0).as_quat())
    hyp = PathHypothesis("still", 1.0, (grasp,), np.zeros((0, 3)), keep_clear=False)
    assert place_base_covering(robot, rmap, [hyp], [pre, grasp], joint_margin_rad=0.0) == []
    cands = place_base_covering(
        robot, rmap, [hyp], [pre, grasp], lifts_m=(0.0, 1.5), joint_margin_rad=0.0
    )
    assert cands and cands[0].lift_m == pytest.approx(1.5)
