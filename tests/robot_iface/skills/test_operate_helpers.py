"""Pure helpers of operating a known object in pieces (``_episode``)."""

from __future__ import annotations

from types import SimpleNamespace

from robot_iface.skills._episode import _CLOSE_VIA_MAP, EpisodeConfig, _seen_elsewhere
from robot_iface.skills._failure import FailureMode

CFG = EpisodeConfig()
DOOR = SimpleNamespace(kind="revolute")
DRAWER = SimpleNamespace(kind="prismatic")


def seen(q_seen: float, q_left: float, model: SimpleNamespace, way: float) -> bool:
    return _seen_elsewhere(q_seen, q_left, model=model, cfg=CFG, way=way)  # type: ignore[arg-type]


def test_a_part_pushed_back_by_more_than_the_cameras_doubt_is_planned_from_there() -> None:
    # kitchen2/fridge#1: re-opened to 0.453 rad, released, the retracting arm pushed it
    # back to 0.308 (0.145 rad, less than one re-grasp step): the next piece of the
    # re-open must start where it stands, not where it was left
    assert seen(0.308, 0.453, DOOR, +1.0)
    # closing, pushed back open
    assert seen(0.50, 0.40, DOOR, -1.0)
    # within the camera's doubt either way: where it was left
    assert not seen(0.43, 0.453, DOOR, +1.0)
    assert not seen(0.48, 0.453, DOOR, +1.0)
    # moved on in the direction of travel by less than a step: the piece covers it
    assert not seen(0.58, 0.453, DOOR, +1.0)
    # more than a step either way
    assert seen(0.62, 0.453, DOOR, +1.0)
    # drawers in metres
    assert seen(0.27, 0.30, DRAWER, +1.0)
    assert not seen(0.29, 0.30, DRAWER, +1.0)
    assert seen(0.35, 0.30, DRAWER, +1.0)


def test_a_stalled_or_unreachable_close_goes_on_from_the_map() -> None:
    assert FailureMode.WORKSPACE_LIMIT in _CLOSE_VIA_MAP
    assert FailureMode.BLOCKED in _CLOSE_VIA_MAP
    assert FailureMode.SLIPPED_DURING_MOTION not in _CLOSE_VIA_MAP
