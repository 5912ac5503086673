"""Simulated room doors: the lever releases the latch, a locked lever stays, a blocked door stops."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from articulation.errors import InvalidInputError
from robot_iface.sim import SimWorld, load_kitchen, parse_kitchen
from robot_iface.sim._doors import LEAF_LINK, LEVER_LINK, RoomDoorSpec

pytestmark = pytest.mark.sim


def _forces(world: SimWorld, d: RoomDoorSpec, *, lever_n: float, push_n: float, s: float) -> None:
    """Press the lever's free end down with ``lever_n`` and the leaf open with ``push_n``."""
    body = world.doors.bodies[d.door_id]
    R = d.X_world_door().rotation_matrix()
    open_dir = -R[:, 0] if d.opens == "push" else R[:, 0]
    for _ in range(round(s / world.time_step_s)):
        X_lever = world.doors.lever_pose(d.door_id)
        tip = X_lever.transform_points([[0.0, d.lever_sign * 0.05, 0.0]])[0]
        if lever_n:
            p.applyExternalForce(
                body, LEVER_LINK, [0, 0, -lever_n], tip.tolist(), p.WORLD_FRAME,
                physicsClientId=world.client,
            )  # fmt: skip
        if push_n:
            at = X_lever.position - 0.3 * R[:, 1] * d.lever_sign
            p.applyExternalForce(
                body, LEAF_LINK, (push_n * open_dir).tolist(), at.tolist(), p.WORLD_FRAME,
                physicsClientId=world.client,
            )  # fmt: skip
        world.step()


@pytest.fixture(scope="module")
def world() -> SimWorld:
    with SimWorld(load_kitchen("rooms1")) as w:
        yield w


def test_rooms1_has_six_doors_of_every_variant() -> None:
    k = load_kitchen("rooms1")
    assert len(k.doors) == 6 and not k.objects
    kinds = {(d.opens, d.hinge, d.lever) for d in k.doors}
    assert {o for o, _, _ in kinds} == {"push", "pull"}
    assert {h for _, h, _ in kinds} == {"left", "right"}
    assert {lv for _, _, lv in kinds} == {"clockwise", "counter_clockwise"}
    assert sum(d.locked for d in k.doors) == 1 and sum(d.blocked for d in k.doors) == 1


@pytest.mark.parametrize("name", ["door_push_left", "door_pull_right"])
def test_the_latch_holds_until_the_lever_is_down(world: SimWorld, name: str) -> None:
    d = world.doors.spec(name)
    _forces(world, d, lever_n=0.0, push_n=40.0, s=1.0)
    assert world.doors.state(name).opening < 0.01, "the latch must hold the leaf"
    assert world.doors.state(name).latched
    _forces(world, d, lever_n=1.0, push_n=0.0, s=0.5)  # below the spring preload
    assert world.doors.state(name).lever_angle < 0.05
    _forces(world, d, lever_n=25.0, push_n=0.0, s=0.5)
    st = world.doors.state(name)
    assert st.lever_angle > d.latch_threshold_rad and not st.latched
    _forces(world, d, lever_n=25.0, push_n=20.0, s=1.0)
    assert world.doors.state(name).opening > 0.3
    # released, the spring returns the lever up
    _forces(world, d, lever_n=0.0, push_n=0.0, s=0.5)
    assert world.doors.state(name).lever_angle < 0.05
    world.doors.set_opening(name, 0.0)


def test_a_locked_lever_does_not_turn_and_the_door_stays(world: SimWorld) -> None:
    d = world.doors.spec("door_locked")
    _forces(world, d, lever_n=60.0, push_n=60.0, s=1.0)
    st = world.doors.state("door_locked")
    assert st.lever_angle < 0.02 and st.opening < 0.01 and st.latched


def test_a_blocked_door_stops_at_its_obstacle(world: SimWorld) -> None:
    d = world.doors.spec("door_blocked")
    _forces(world, d, lever_n=25.0, push_n=60.0, s=1.5)
    q = world.doors.state("door_blocked").opening
    assert 0.03 < q < 0.2, f"the blocked door must open a little and stop (got {q:.3f} rad)"


def test_the_lever_frame_matches_its_spec_when_closed(world: SimWorld) -> None:
    for d in world.kitchen.doors:
        world.doors.set_opening(d.door_id, 0.0)
    _forces(world, world.kitchen.doors[0], lever_n=0.0, push_n=0.0, s=0.5)
    for d in world.kitchen.doors:
        X = world.doors.lever_pose(d.door_id)
        assert np.allclose(X.position, d.X_world_handle().position, atol=5e-3)


BAD = """
name = "bad"
[room]
size = [4.0, 4.0]
[robot]
start = [1.0, 1.0, 0.0]
[[doors]]
name = "d"
position = [2.0, 2.0]
size = [0.9, 2.0]
hinge = "left"
opens = "push"
"""


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("wall = 1.0\n", "wall"),
        ('handle = { direction = "up" }\n', "direction"),
        ("physics = { latch_threshold = 0.9 }\n", "latch_threshold"),
        ("colour = 1\n", "unknown key"),
    ],
)
def test_bad_door_specs_fail_clearly(extra: str, message: str) -> None:
    parse_kitchen(BAD, source="bad.toml")
    with pytest.raises(InvalidInputError, match=message):
        parse_kitchen(BAD + extra, source="bad.toml")
    with pytest.raises(InvalidInputError, match="hinge"):
        parse_kitchen(BAD.replace('hinge = "left"\n', ""), source="bad.toml")
