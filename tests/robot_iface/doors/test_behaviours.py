"""Room-door behaviours in the simulator: only the Robot protocol drives them; the tests
check the outcome against the simulator's ground truth."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from knowledge import SemanticMap
from robot_iface.robot import BasePose
from robot_iface.sim import SimConfig, SimRobot
from robot_iface.skills import _doors
from robot_iface.skills._door_tasks import door_facts_of, traverse_door
from robot_iface.skills._doors import DoorConfig, DoorResult
from robot_iface.skills._failure import FailureMode, SkillOutcome

pytestmark = pytest.mark.sim

#: The coarse point is off the lever's centre by a few cm, as a click would be.
CLICK_ERROR = np.array([0.0, 0.02, -0.015])
#: The contact force every behaviour must stay under (the seed's 20 N).
LIMIT_N = DoorConfig().limit_n
#: Against the blocked (rigid) leaf the filtered peak may pass the limit by this much: the
#: stop is decided on the filtered force, which follows a chattering contact's impulses
#: by a control cycle (docs/doors.md, force control).
BLOCKED_MARGIN_N = 1.0


def _force_bounded(result: DoorResult) -> None:
    """The filtered wrist force stayed under the limit in every phase."""
    assert result.phase_peaks_n, result
    assert result.max_force_n < LIMIT_N, result.phase_peaks_n
    assert all(peak < LIMIT_N for _, peak in result.phase_peaks_n), result.phase_peaks_n


def _attempt(
    name: str,
    *,
    traverse: bool,
    click_error: npt.ArrayLike = CLICK_ERROR,
    base_offset: tuple[float, float, float] = (-1.1, 0.05, 0.05),
) -> tuple[DoorResult, SimRobot, SemanticMap, str]:
    robot = SimRobot(SimConfig(kitchen="rooms1", seed=0, renderer="tiny"))
    d = robot.world.doors.spec(name)
    h = d.X_world_handle().position
    dx, dy, yaw = base_offset
    robot.reset_base(BasePose(h[0] + dx, h[1] + dy, yaw))
    smap = SemanticMap.open("memory:")
    door = f"https://w3id.org/artimap/data/{d.door_id}"
    result, _ = traverse_door(
        smap, robot, door, point_world=h + np.asarray(click_error), rng=np.random.default_rng(0),
        traverse=traverse,
    )  # fmt: skip
    return result, robot, smap, door


def _hand_clear_of(robot: SimRobot, name: str) -> bool:
    d = robot.world.doors.spec(name)
    X_world_gripper = robot.base_pose().as_pose() @ robot.forward_kinematics()
    face_x = d.X_world_door().inverse().transform_points([X_world_gripper.position])[0][0]
    return bool(face_x > 0.1)


def _episode_note(smap: SemanticMap, door: str) -> tuple[str, str | None, str]:
    (ep,) = smap.episodes(door)
    return ep.outcome, ep.failure_mode, ep.note or ""


def test_push_door_clockwise_lever_is_opened_and_traversed() -> None:
    result, robot, smap, door = _attempt("door_push_right", traverse=True)
    with robot:
        st = robot.world.doors.state("door_push_right")
        assert result.lever_direction == "clockwise"
        assert result.hinge == "right"
        assert result.pushable is True
        assert result.doorway_width_m == pytest.approx(0.9, abs=0.06)
        assert st.opening > 0.3
        assert result.outcome is SkillOutcome.SUCCEEDED, result
        assert result.traversed
        # the robot ends beyond the door plane (the wall at x = 3.0, its front at x < 3)
        assert robot.base_pose().x > 3.3
        outcome, mode, note = _episode_note(smap, door)
        assert outcome == "succeeded" and mode is None
        assert "lever_direction=clockwise" in note and "hinge=right" in note
        assert smap.handle_of(door).kind == "lever"
        model = smap.current_model(door)
        assert model is not None and model.kind == "revolute"
        facts = door_facts_of(smap, door)
        assert (facts.lever_direction, facts.hinge, facts.opens) == ("clockwise", "right", "push")
        assert facts.locked_seen is False
        assert facts.doorway_width_m == pytest.approx(0.9, abs=0.06)
        _force_bounded(result)


def test_push_door_counter_clockwise_lever_is_released_and_traversed() -> None:
    result, robot, smap, door = _attempt("door_push_left", traverse=True)
    with robot:
        st = robot.world.doors.state("door_push_left")
        assert result.lever_direction == "counter_clockwise", result.notes
        assert result.hinge == "left"
        assert result.pushable is True
        assert result.outcome is SkillOutcome.SUCCEEDED, result
        assert result.traversed and robot.base_pose().x > 3.3
        assert st.opening > 0.3
        facts = door_facts_of(smap, door)
        assert (facts.lever_direction, facts.hinge, facts.opens) == (
            "counter_clockwise", "left", "push",
        )  # fmt: skip
        _force_bounded(result)


def test_pull_door_is_pulled_open_swung_aside_and_traversed() -> None:
    # a pull door does not move when pushed; the twisted lever is pressed down and dragged
    # along the hinge arc (pull_open_rad), then the free edge is grasped from a base pose
    # out of the leaf's sweep and swung aside by turning the robot about the hinge, and
    # the base drives through the passage left by the swung leaf
    cfg = DoorConfig()
    result, robot, smap, door = _attempt("door_pull_left", traverse=True)
    with robot:
        st = robot.world.doors.state("door_pull_left")
        assert result.lever_direction == "counter_clockwise", result.notes
        assert result.pushable is False and result.opens == "pull", result.notes
        assert result.outcome is SkillOutcome.SUCCEEDED, result
        assert result.traversed, result.notes
        # the robot ends beyond the door plane (the wall at x = 3.0, its front at x < 3)
        assert robot.base_pose().x > 3.3
        # swung open past swing_min_rad (true opening), measured from the hand
        assert result.opening_rad is not None
        assert st.opening >= cfg.swing_min_rad, st
        assert result.opening_rad == pytest.approx(st.opening, abs=0.05)
        (ep,) = smap.episodes(door)
        assert (ep.action, ep.outcome) == ("traverse", "succeeded")
        facts = door_facts_of(smap, door)
        assert (facts.opens, facts.hinge) == ("pull", "left")
        _force_bounded(result)


def test_locked_door_is_reported_locked_and_nothing_is_forced() -> None:
    result, robot, smap, door = _attempt("door_locked", traverse=True)
    with robot:
        st = robot.world.doors.state("door_locked")
        assert result.failure_mode is FailureMode.LOCKED and result.locked
        assert result.phase == "probe"  # stopped before any twist or push
        assert st.opening < 0.005 and st.lever_angle < 0.03
        assert _hand_clear_of(robot, "door_locked")
        outcome, mode, note = _episode_note(smap, door)
        assert (outcome, mode) == ("failed", "locked") and "locked=true" in note
        assert door_facts_of(smap, door).locked_seen is True
        _force_bounded(result)


def test_blocked_door_stops_at_the_force_limit_not_beyond() -> None:
    result, robot, smap, door = _attempt("door_blocked", traverse=True)
    with robot:
        st = robot.world.doors.state("door_blocked")
        assert result.failure_mode is FailureMode.BLOCKED, result
        assert result.pushable is True
        assert 0.02 < st.opening < 0.2
        assert _hand_clear_of(robot, "door_blocked")
        outcome, mode, _ = _episode_note(smap, door)
        assert (outcome, mode) == ("failed", "blocked")
        # stopped while pushing the leaf along its arc, before any base motion
        assert result.phase == "push", result.notes
        assert robot.base_pose().x < 2.5
        # stopped at the force limit, not beyond it (filtered, every phase)
        assert result.max_force_n <= LIMIT_N + BLOCKED_MARGIN_N, result.phase_peaks_n


def test_a_locked_lever_that_does_not_turn_under_the_twist_is_reported_locked(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # as in the doors protocol's trial door_locked#2: the probes took one end of the locked
    # lever for a free one, so the twist ran and stalled at once. That is a locked door:
    # reported locked (not only the failure mode), nothing forced, no lever direction
    real = _doors._press
    first: list[np.ndarray] = []

    def mistaken(
        arm: _doors._DoorArm, at: np.ndarray, cfg: DoorConfig, t: np.ndarray
    ) -> tuple[str, float, float]:
        verdict = real(arm, at, cfg, t)
        first.append(np.asarray(at))
        # the first press is probe_offset_m to the left of the contact; right of it, "moves"
        if float((at - first[0]) @ t) > cfg.probe_offset_m + 0.005:
            return "moves", 3.0, 0.0
        return verdict

    monkeypatch.setattr(_doors, "_press", mistaken)
    result, robot, smap, door = _attempt("door_locked", traverse=True)
    with robot:
        st = robot.world.doors.state("door_locked")
        assert result.phase == "twist", result.notes  # the twist ran
        assert result.failure_mode is FailureMode.LOCKED, result.notes
        assert result.locked, result.notes
        assert result.lever_direction is None
        # the twist stopped at its cap (the locked lever's hold gives ~0.12 rad under it),
        # far short of releasing the latch: the leaf did not move
        assert st.latched and st.opening < 0.005
        assert st.lever_angle < 0.5 * robot.world.doors.spec("door_locked").latch_threshold_rad
        assert _hand_clear_of(robot, "door_locked")
        outcome, mode, note = _episode_note(smap, door)
        assert (outcome, mode) == ("failed", "locked") and "locked=true" in note
        assert door_facts_of(smap, door).locked_seen is True
        _force_bounded(result)


def test_a_click_near_the_bars_free_end_finds_the_lever_and_releases_it() -> None:
    # the doors protocol's trial door_push_right#1: the click 3.7 cm off towards the bar's
    # free end. The sweep pressed the free end down (found it low), the hand then struck
    # the returned bar's front (38 N), the free-side probes found nothing beyond the end
    # and the twist lost the contact. Now the bar's top is touched again at rest, a press
    # at the contact tells the free end, and every probe motion is capped
    result, robot, _, _ = _attempt(
        "door_push_right",
        traverse=False,
        click_error=(-0.0247, -0.0373, 0.0124),
        base_offset=(-1.11, 0.074, -0.077),
    )
    with robot:
        d = robot.world.doors.spec("door_push_right")
        st = robot.world.doors.state("door_push_right")
        assert result.X_world_handle is not None
        err = float(np.linalg.norm(result.X_world_handle.position - d.X_world_handle().position))
        assert err < 0.05, err
        assert result.lever_direction == "clockwise", result.notes
        assert result.pushable is True, result.notes
        assert result.outcome is SkillOutcome.SUCCEEDED, result.notes
        assert st.opening > 0.3
        _force_bounded(result)
