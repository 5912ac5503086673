"""A simulated kitchen built from a semantic map: bodies move along the map's models."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from articulation import Pose
from articulation.errors import InvalidInputError, NotFoundError
from knowledge import (
    ArticulatedObjectRecord,
    HandleRecord,
    KitchenRecord,
    ModelRecord,
    PrismaticParameters,
    RevoluteParameters,
    RigidParameters,
    SemanticMap,
)
from robot_iface import _cli_sim
from robot_iface.sim import (
    SimWorld,
    build_kitchen_from_map,
    kitchen_from_map,
    kitchen_to_toml,
    load_kitchen,
    parse_kitchen,
    validate_kitchen,
)

pytestmark = pytest.mark.sim

K = "https://example.org/kitchen9"
DRAWER = K + "/drawer"
DOOR = K + "/door"
#: Fronts at y = 2.0 face -y; their right (object y) is world +x.
FACING_MINUS_Y = Pose.from_xyz_rpy((0.0, 0.0, 0.0), (0.0, 0.0, -math.pi / 2)).quaternion


def _front(x: float, z: float) -> Pose:
    return Pose((x, 2.0, z), FACING_MINUS_Y)


def _write_map(smap: SemanticMap) -> None:
    """A drawer (prismatic along -y, 0.35 m) and a left-hinged door whose map axis points
    up, so it opens at negative q (range (-1.2, 0))."""
    smap.put(
        KitchenRecord(K, "kitchen9"),
        ArticulatedObjectRecord(DRAWER, "drawer", K, _front(1.0, 0.6), (0.5, 0.2, 0.5)),
        HandleRecord(DRAWER + "/h", DRAWER, "bar", Pose((1.0, 1.96, 0.65), FACING_MINUS_Y)),
        ModelRecord(
            DRAWER + "/m",
            DRAWER,
            "prismatic",
            PrismaticParameters((1.0, 1.96, 0.65), (0.0, -1.0, 0.0)),
            (0.0, 0.35),
            "learned",
        ),
        ArticulatedObjectRecord(DOOR, "cabinet_door", K, _front(2.0, 0.5), (0.5, 0.7, 0.5)),
        HandleRecord(
            DOOR + "/h",
            DOOR,
            "knob",
            Pose((2.2, 1.96, 0.6), FACING_MINUS_Y),
            specular=True,
        ),
        ModelRecord(
            DOOR + "/m",
            DOOR,
            "revolute",
            RevoluteParameters((1.75, 2.0, 0.5), (0.0, 0.0, 1.0), 0.45),
            (-1.2, 0.0),
            "learned",
        ),
        robot="r1",
    )


@pytest.fixture
def smap() -> SemanticMap:
    m = SemanticMap.open("memory:")
    _write_map(m)
    return m


def test_a_written_map_becomes_a_world_that_moves_along_its_models(smap: SemanticMap) -> None:
    built = build_kitchen_from_map(smap, K)
    assert built.skipped == ()
    assert sorted(built.object_iris.values()) == [DOOR, DRAWER]
    ids = {iri: oid for oid, iri in built.object_iris.items()}
    door_spec = built.spec.object(ids[DOOR])
    assert (door_spec.kind, door_spec.hinge, door_spec.handle.kind) == (
        "cabinet_door",
        "left",
        "knob",
    )
    assert door_spec.handle.specular
    with SimWorld(built.spec) as world:
        drawer = world.ground_truth(ids[DRAWER])
        assert drawer.joint_type == "prismatic"
        assert drawer.limits == pytest.approx((0.0, 0.35))
        assert np.allclose(drawer.axis_direction_world, (0.0, -1.0, 0.0), atol=1e-9)
        assert np.allclose(drawer.X_world_handle_closed.position, (1.0, 1.96, 0.65), atol=1e-6)
        world.set_opening(ids[DRAWER], 0.3)
        moved = world.handle_pose(ids[DRAWER]).position - drawer.X_world_handle_closed.position
        assert np.allclose(moved, (0.0, -0.3, 0.0), atol=1e-6)

        door = world.ground_truth(ids[DOOR])
        assert door.joint_type == "revolute"
        assert door.limits == pytest.approx((0.0, 1.2))  # the map's (-1.2, 0) about +z
        assert np.allclose(door.axis_point_world[:2], (1.75, 2.0), atol=1e-9)
        assert abs(door.axis_direction_world[2]) == pytest.approx(1.0)
        closed = door.X_world_handle_closed.position
        assert np.allclose(closed, (2.2, 1.96, 0.6), atol=1e-6)
        world.set_opening(ids[DOOR], 1.0)
        # The model: rotate the closed handle by q_map = -1.0 about +z through (1.75, 2.0).
        c, s = math.cos(-1.0), math.sin(-1.0)
        r = closed[:2] - (1.75, 2.0)
        expected = np.array([1.75 + c * r[0] - s * r[1], 2.0 + s * r[0] + c * r[1], 0.6])
        assert np.allclose(world.handle_pose(ids[DOOR]).position, expected, atol=1e-6)

        # Physics: a push of 3x the breakaway force at each handle opens it along its model.
        for oid in ids.values():
            world.set_opening(oid, 0.0)
            gt = world.ground_truth(oid)
            force = 3.0 * gt.breakaway_force_n * world.opening_direction_world(oid)
            world.set_external_force(oid, force)
        for _ in range(120):
            world.step()
        assert world.opening(ids[DRAWER]) > 0.02 and world.opening(ids[DOOR]) > 0.05
        moved = world.handle_pose(ids[DRAWER]).position - drawer.X_world_handle_closed.position
        assert np.allclose(moved[[0, 2]], 0.0, atol=1e-4) and moved[1] < -0.02
        r_now = world.handle_pose(ids[DOOR]).position[:2] - (1.75, 2.0)
        assert np.linalg.norm(r_now) == pytest.approx(np.linalg.norm(r), abs=1e-4)
        assert (
            r[0] * r_now[1] - r[1] * r_now[0] < 0.0
        )  # turned by negative q about the map's +z axis


def test_knowrob_map_becomes_a_loadable_world(shared_data: Path) -> None:
    smap = SemanticMap.open("memory:")
    smap.import_file(shared_data / "knowrob_maps" / "ias_semantic_map.owl")
    (kitchen,) = smap.list_kitchens()
    built = build_kitchen_from_map(smap, kitchen.iri)
    validate_kitchen(built.spec)
    reasons = {s.iri.rsplit("#", 1)[-1]: s.reason for s in built.skipped}
    assert len(built.spec.objects) + len(reasons) == 21
    # The file's drawers have no joints at all: reported, not a crash.
    for i in range(8):
        assert "no current articulation model" in reasons[f"drawer{i}"]
        assert reasons[f"drawer{i}"].startswith("object <http://knowrob.org/kb/")
    assert "no axis" in reasons["closet0"]  # no handle either: the hinge side is unknown
    assert len(built.spec.objects) == 9
    assert {o.kind for o in built.spec.objects} == {"cabinet_door"}
    with SimWorld(built.spec) as world:
        assert len(world.bodies) == 9
        joints = [
            p.getJointInfo(body, j, physicsClientId=world.client)[2]
            for body in world.bodies.values()
            for j in range(p.getNumJoints(body, physicsClientId=world.client))
        ]
        assert joints.count(p.JOINT_REVOLUTE) == 9
        assert joints.count(p.JOINT_PRISMATIC) == 0
        for oid in world.kitchen.object_ids:
            world.set_opening(oid, 1.0)
            assert world.opening(oid) == pytest.approx(1.0)
    with pytest.warns(UserWarning, match=r"12 map object\(s\) skipped: object <.*drawer0>"):
        kitchen_from_map(smap, kitchen.iri)
    with pytest.raises(InvalidInputError, match=r"closet0> cannot become a body"):
        build_kitchen_from_map(smap, kitchen.iri, strict=True)


def test_an_invalid_model_is_a_clear_error_naming_the_object(smap: SemanticMap) -> None:
    smap.put(
        ModelRecord(
            DRAWER + "/m2",
            DRAWER,
            "prismatic",
            PrismaticParameters((1.0, 1.96, 0.65), (0.0, 0.0, 1.0)),
            (0.0, 0.3),
            "learned",
        )
    )
    with pytest.raises(
        InvalidInputError, match=r"<https://example.org/kitchen9/drawer>.*horizontal"
    ):
        build_kitchen_from_map(smap, K)
    smap.put(
        ModelRecord(
            DRAWER + "/m3",
            DRAWER,
            "rigid",
            RigidParameters(Pose((1.0, 1.96, 0.65))),
            None,
            "learned",
        )
    )
    with pytest.raises(InvalidInputError, match=r"kitchen9/drawer>: its current model is rigid"):
        build_kitchen_from_map(smap, K)
    smap.put(
        ModelRecord(
            DOOR + "/m2",
            DOOR,
            "revolute",
            RevoluteParameters((1.75, 2.0, 0.5), (0.6, 0.0, 0.8), 0.45),
            (0.0, 1.0),
            "learned",
        ),
        ModelRecord(
            DRAWER + "/m4",
            DRAWER,
            "prismatic",
            PrismaticParameters((1.0, 1.96, 0.65), (0.0, -1.0, 0.0)),
            (0.0, 0.6),
            "learned",
        ),
    )
    with pytest.raises(
        InvalidInputError, match=r"kitchen9/door>: its hinge axis .* must be vertical"
    ):
        build_kitchen_from_map(smap, K)
    smap.put(
        ModelRecord(
            DOOR + "/m3",
            DOOR,
            "revolute",
            RevoluteParameters((1.75, 2.0, 0.5), (0.0, 0.0, 1.0), 0.45),
            (0.0, 1.0),
            "learned",
        )
    )
    with pytest.raises(InvalidInputError, match=r"kitchen9/door>: the model's range .* must open"):
        build_kitchen_from_map(smap, K)  # +q about +z at a left hinge swings into the body
    smap.put(
        ModelRecord(
            DOOR + "/m4",
            DOOR,
            "revolute",
            RevoluteParameters((2.25, 2.0, 0.5), (0.0, 0.0, 1.0), 0.45),
            (0.0, 1.0),
            "learned",
        )
    )
    with pytest.raises(InvalidInputError, match=r"kitchen9/drawer>: its stroke 0.600 m"):
        build_kitchen_from_map(smap, K)


def test_a_map_kitchen_round_trips_through_a_spec_file(smap: SemanticMap) -> None:
    spec = kitchen_from_map(smap, K)
    again = parse_kitchen(kitchen_to_toml(spec), source="again")
    for a, b in zip(spec.objects, again.objects, strict=True):
        assert (a.object_id, a.kind, a.hinge, a.position, a.yaw, a.limits) == (
            b.object_id,
            b.kind,
            b.hinge,
            b.position,
            b.yaw,
            b.limits,
        )
        assert (a.handle.offset_m, a.handle.standoff_m, a.handle.kind, a.handle.specular) == (
            b.handle.offset_m,
            b.handle.standoff_m,
            b.handle.kind,
            b.handle.specular,
        )
        assert a.physics.mass_kg == b.physics.mass_kg and a.physics.friction == b.physics.friction
    assert (again.room_size, again.robot_start) == (spec.room_size, spec.robot_start)
    shipped = load_kitchen("kitchen5")
    assert [o.breakaway_force_n() for o in shipped.objects] == [
        o.breakaway_force_n() for o in parse_kitchen(kitchen_to_toml(shipped)).objects
    ]


def test_sim_show_builds_the_kitchen_from_a_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    store = tmp_path / "map"
    with SemanticMap.open(str(store)) as m:
        _write_map(m)
    parser = argparse.ArgumentParser(prog="artimap")
    _cli_sim.register(parser.add_subparsers(dest="command"))
    out = tmp_path / "out"
    args = parser.parse_args(
        ["sim", "show", "--map", str(store), "--out", str(out), "--renderer", "tiny"]
    )
    assert args.handler(args) == 0
    printed = capsys.readouterr().out.split()
    assert printed[0] == str(out / "kitchen.toml") and printed[-1] == str(out / "top.png")
    spec = load_kitchen(out / "kitchen.toml")
    assert [o.name for o in spec.objects] == ["door", "drawer"]
    args = parser.parse_args(
        ["sim", "show", "--map", str(store), "--kitchen-iri", K + "x", "--out", str(out)]
    )
    with pytest.raises(NotFoundError, match="kitchen9x"):
        args.handler(args)
