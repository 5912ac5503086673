"""Kitchen specs: every shipped kitchen loads; bad specs fail with clear errors."""

from __future__ import annotations

import dataclasses

import pytest

from articulation.errors import InvalidInputError, NotFoundError
from robot_iface.sim import kitchen_names, load_kitchen, parse_kitchen, validate_kitchen

GOOD = """
name = "tiny"
[room]
size = [3.0, 3.0]
[robot]
start = [1.5, 1.0, 1.5707963]
[[boxes]]
name = "counter"
center = [0.6, 2.7, 0.9]
size = [0.6, 0.6, 0.04]
[[objects]]
name = "drawer"
kind = "drawer"
position = [0.6, 2.4, 0.5]
yaw = -1.5707963
size = [0.6, 0.3, 0.58]
limits = [0.0, 0.4]
physics = { mass = 3.0, friction = 4.0 }
handle = { kind = "bar", length = 0.16 }
"""


def test_every_shipped_kitchen_loads() -> None:
    names = kitchen_names()
    assert len(names) >= 1
    for name in names:
        kitchen = load_kitchen(name)
        assert kitchen.name == name
        assert all(oid.startswith(f"{name}/") for oid in kitchen.object_ids)
        assert len(set(kitchen.object_ids)) == len(kitchen.object_ids)


def test_good_spec_parses_with_stable_ids() -> None:
    kitchen = parse_kitchen(GOOD, source="tiny.toml")
    (drawer,) = kitchen.objects
    assert drawer.object_id == "tiny/drawer"
    assert drawer.joint_type == "prismatic"
    assert drawer.breakaway_force_n() == pytest.approx(4.0)
    assert kitchen.object("drawer") is drawer
    with pytest.raises(NotFoundError, match="no object 'nope'"):
        kitchen.object("nope")


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('kind = "drawer"', 'kind = "trapdoor"', r"tiny\.toml.*'drawer'.*unknown kind 'trapdoor'"),
        ("size = [0.6, 0.3, 0.58]", "size = [0.6, -0.3, 0.58]", r"'drawer'.*size must be positive"),
        (
            'handle = { kind = "bar", length = 0.16 }\n',
            "",
            r"'drawer'.*missing required table 'handle'",
        ),
        ('handle = { kind = "bar"', 'handle = { kind = "hook"', r"'drawer'.*unknown kind 'hook'"),
        (
            "center = [0.6, 2.7, 0.9]",
            "center = [0.6, 2.6, 0.5]",
            r"box 'counter' overlaps object 'drawer'",
        ),
        ("limits = [0.0, 0.4]", "limits = [0.4, 0.1]", r"'drawer'.*limits must satisfy"),
        (
            "position = [0.6, 2.4, 0.5]",
            "position = [0.6, 3.4, 0.5]",
            r"object 'drawer' must lie inside the room",
        ),
        ("mass = 3.0", "mass = 3.0, springiness = 2", r"unknown key\(s\) springiness"),
        ("length = 0.16", "length = 0.9", r"handle.*must lie inside"),
    ],
)
def test_bad_specs_fail_clearly(old: str, new: str, message: str) -> None:
    assert old in GOOD
    with pytest.raises(InvalidInputError, match=message):
        parse_kitchen(GOOD.replace(old, new), source="tiny.toml")


def test_overlapping_objects_are_rejected() -> None:
    second = GOOD.split("[[objects]]")[1].replace('name = "drawer"', 'name = "drawer2"')
    second = second.replace("position = [0.6, 2.4, 0.5]", "position = [0.8, 2.4, 0.55]")
    with pytest.raises(InvalidInputError, match=r"object 'drawer' overlaps object 'drawer2'"):
        parse_kitchen(GOOD + "[[objects]]" + second, source="tiny.toml")


def test_door_needs_a_hinge_side_and_bad_toml_is_clear() -> None:
    door = GOOD.replace('kind = "drawer"', 'kind = "cabinet_door"').replace(
        "[0.0, 0.4]", "[0.0, 1.5]"
    )
    with pytest.raises(InvalidInputError, match=r"missing required key 'hinge'"):
        parse_kitchen(door, source="tiny.toml")
    kitchen = parse_kitchen(
        door.replace('kind = "cabinet_door"', 'kind = "cabinet_door"\nhinge = "left"')
    )
    assert kitchen.objects[0].joint_type == "revolute"
    with pytest.raises(InvalidInputError, match=r"tiny\.toml: not valid TOML"):
        parse_kitchen("name = ", source="tiny.toml")
    with pytest.raises(NotFoundError, match="neither a shipped kitchen"):
        load_kitchen("no_such_kitchen")


def test_kitchens_built_in_code_are_validated_too() -> None:
    kitchen = parse_kitchen(GOOD, source="tiny.toml")
    (drawer,) = kitchen.objects
    twin = dataclasses.replace(drawer, name="twin", object_id="tiny/twin", position=(0.7, 2.4, 0.5))
    crowded = dataclasses.replace(kitchen, objects=(drawer, twin), source="from the map")
    with pytest.raises(
        InvalidInputError, match=r"from the map: object 'drawer' overlaps object 'twin'"
    ):
        validate_kitchen(crowded)


def test_sim_package_exports_a_sorted_complete_all() -> None:
    import robot_iface.sim as sim

    assert list(sim.__all__) == sorted(sim.__all__)
    assert all(hasattr(sim, name) for name in sim.__all__)
