"""Recordings are read back with rerun's own reader (rerun.chunk.RrdReader)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from articulation import Pose
from knowledge import (
    ArticulatedObjectRecord,
    HandleRecord,
    ModelRecord,
    PrismaticParameters,
    RevoluteParameters,
    SemanticMap,
)
from robot_iface.robot import BasePose, CameraIntrinsics, RGBDFrame
from robot_iface.viz import NullRecorder, RerunRecorder, entity_name, render_map, sample_model

KITCHEN = "https://w3id.org/artimap/data/kitchen/k1"
DRAWER = "https://w3id.org/artimap/data/object/drawer_a"
DOOR = "https://w3id.org/artimap/data/object/door_b"
Q0 = np.array([0.0, 0.0, 0.0, 1.0])


def _map() -> SemanticMap:
    smap = SemanticMap.open("memory:")
    smap.add(
        ArticulatedObjectRecord(
            DRAWER,
            "drawer",
            KITCHEN,
            Pose(np.array([1.0, 0.0, 0.7]), Q0),
            np.array([0.5, 0.2, 0.5]),
        ),
        HandleRecord(DRAWER + "/handle", DRAWER, "bar", Pose(np.array([1.03, 0.0, 0.75]), Q0)),
        ArticulatedObjectRecord(
            DOOR,
            "cabinet_door",
            KITCHEN,
            Pose(np.array([1.0, 1.0, 0.5]), Q0),
            np.array([0.4, 0.7, 0.5]),
        ),
        HandleRecord(DOOR + "/handle", DOOR, "bar", Pose(np.array([1.03, 1.15, 0.6]), Q0)),
    )
    smap.put(
        ModelRecord(
            DRAWER + "/model",
            DRAWER,
            "prismatic",
            PrismaticParameters(np.array([1.03, 0.0, 0.75]), np.array([1.0, 0.0, 0.0])),
            (0.0, 0.45),
            "learned",
        ),
        ModelRecord(
            DOOR + "/model",
            DOOR,
            "revolute",
            RevoluteParameters(np.array([1.0, 0.8, 0.0]), np.array([0.0, 0.0, 1.0]), 0.35),
            (0.0, 1.5),
            "learned",
        ),
    )
    return smap


def _entities(path: Path) -> dict[str, list[str]]:
    store = RrdReader(path).store()
    out: dict[str, list[str]] = {}
    for chunk in store.stream().to_chunks():
        out.setdefault(str(chunk.entity_path), []).extend(chunk.timeline_names)
    return out


def test_render_map_holds_objects_handles_models(tmp_path: Path) -> None:
    smap = _map()
    rrd = tmp_path / "map.rrd"
    assert render_map(smap, rrd) == 2
    ents = _entities(rrd)
    for obj in ("drawer_a", "door_b"):
        base = f"/map/k1/{obj}"
        for part in ("front", "handle", "model/axis", "model/range", "model/trajectory"):
            assert f"{base}/{part}" in ents, (base, part, sorted(ents))
    assert "sim_time" in ents["/map/k1/drawer_a/front"]
    # the sampled model is a line strip through its samples, drawn as points too
    columns = {
        name
        for c in RrdReader(rrd).store().stream().to_chunks()
        if str(c.entity_path) == "/map/k1/door_b/model/trajectory"
        for name in c.to_record_batch().schema.names
    }
    assert {"LineStrips3D:strips", "Points3D:positions"} <= columns, sorted(columns)


def test_sampled_models_follow_their_geometry() -> None:
    smap = _map()
    drawer = sample_model(smap.current_model(DRAWER), np.array([1.03, 0.0, 0.75]), n=10)
    assert drawer.shape == (10, 3)
    assert np.allclose(drawer[-1], [1.48, 0.0, 0.75])
    handle = np.array([1.03, 1.15, 0.6])
    door = sample_model(smap.current_model(DOOR), handle, n=20)
    radii = np.linalg.norm(door[:, :2] - [1.0, 0.8], axis=1)
    assert np.allclose(radii, 0.35) and np.allclose(door[:, 2], 0.6)
    assert np.allclose(
        door[0, :2],
        [1.0, 0.8] + 0.35 * (handle[:2] - [1.0, 0.8]) / np.linalg.norm(handle[:2] - [1.0, 0.8]),
    )
    assert sample_model(None, None).shape == (0, 3)
    learned = ModelRecord(
        DOOR + "/learned",
        DOOR,
        "revolute",
        RevoluteParameters(
            np.array([1.0, 0.8, 0.6]),
            np.array([0.0, 0.0, 1.0]),
            0.35,
            reference_direction=np.array([0.0, 1.0, 0.0]),
        ),
        (0.0, np.pi / 2),
        "learned",
    )
    arc = sample_model(learned, handle, n=3)
    assert np.allclose(
        arc,
        [
            [1.0, 1.15, 0.6],
            [1.0 - 0.35 * np.sqrt(0.5), 0.8 + 0.35 * np.sqrt(0.5), 0.6],
            [0.65, 0.8, 0.6],
        ],
    )


def test_a_learning_session_on_the_time_line(tmp_path: Path, rng: np.random.Generator) -> None:
    rrd = tmp_path / "session.rrd"
    k = CameraIntrinsics(fx=50.0, fy=50.0, cx=16.0, cy=12.0, width=32, height=24)
    frame = RGBDFrame(
        rng.integers(0, 255, (24, 32, 3), dtype=np.uint8),
        np.full((24, 32), 1.5, dtype=np.float32),
        k,
        Pose(np.array([0.0, 0.0, 1.4]), Q0),
    )
    with RerunRecorder("test", rrd=rrd) as rec:
        smap = _map()
        rec.log_map(smap)
        observed = []
        for i in range(6):
            rec.set_time(0.1 * i)
            observed.append([1.03 + 0.01 * i, 0.0, 0.75])
            rec.log_learning(
                DRAWER,
                np.array(observed),
                model_points=np.array(observed) + 0.001,
                posterior={"rigid": 0.1, "prismatic": 0.8, "revolute": 0.1},
                force_n=10.0 + i,
            )
            rec.log_robot(BasePose(0.1 * i, 0.0, 0.0), Pose(np.array(observed[-1]), Q0))
        rec.log_camera(frame)
        rec.log_cloud(frame.point_cloud())
        rec.log_detections([Pose(np.array([1.0, 0.0, 0.7]), Q0)])
        rec.log_part(DRAWER, KITCHEN, rng.normal(size=(20, 3)))
        rec.log_text("drawer_a: explore succeeded")
    ents = _entities(rrd)
    expected = [
        "/learning/drawer_a/observed",
        "/learning/drawer_a/model",
        "/plots/posterior/prismatic",
        "/plots/force",
        "/robot/base",
        "/robot/gripper",
        "/robot/camera",
        "/robot/camera/rgb",
        "/robot/camera/depth",
        "/robot/cloud",
        "/detections/handles",
        "/map/k1/drawer_a/part",
        "/log",
    ]
    for e in expected:
        assert e in ents, (e, sorted(ents))
        assert "sim_time" in ents[e]
    force_rows = sum(
        c.num_rows
        for c in RrdReader(rrd).store().stream().to_chunks()
        if str(c.entity_path) == "/plots/force"
    )
    assert force_rows == 6
    assert RrdReader(rrd).blueprints(), "the recording carries the shipped blueprint"


def test_null_recorder_and_names() -> None:
    with NullRecorder() as rec:
        rec.log_force(3.0)
        rec.log_map(None)
    assert entity_name("https://w3id.org/artimap/data/object/drawer 1#x") == "x"
    assert entity_name("https://a/b/drawer 1/") == "drawer_1"
    assert entity_name(None) == "unnamed"
    with pytest.raises(ValueError, match="rrd, connect or spawn"):
        RerunRecorder("x")


def test_replay_learning_puts_observed_model_and_posterior_on_the_time_line(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    from robot_iface.viz import replay_learning

    q = np.linspace(0.0, 0.3, 80)
    xyz = np.array([1.0, 0.5, 0.8]) + q[:, None] * np.array([1.0, 0.0, 0.0])
    xyz = xyz + rng.normal(scale=0.002, size=xyz.shape)
    traj = np.hstack([xyz, np.tile(Q0, (len(q), 1))])
    rrd = tmp_path / "learn.rrd"
    with RerunRecorder("test", rrd=rrd) as rec:
        steps = replay_learning(rec, DRAWER, traj, t0_s=2.0, every=10, fits=4)
    assert steps == 12  # poses 0, 10, ..., 70, the fits at 19, 39, 59 and the last one
    chunks = list(RrdReader(rrd).store().stream().to_chunks())
    rows: dict[str, int] = {}
    for c in chunks:
        rows[str(c.entity_path)] = rows.get(str(c.entity_path), 0) + c.num_rows
        if str(c.entity_path).startswith("/learning"):
            assert "sim_time" in c.timeline_names
    assert rows["/learning/drawer_a/observed"] == steps
    assert rows["/learning/drawer_a/model"] >= 1
    assert rows["/plots/posterior/prismatic"] == 4  # one per fit
    series = []
    for c in chunks:
        if str(c.entity_path) == "/plots/posterior/prismatic":
            batch = c.to_record_batch()
            series += zip(
                batch.column("sim_time").to_pylist(),
                batch.column("Scalars:scalars").to_pylist(),
                strict=True,
            )
    series.sort(key=lambda tv: tv[0])
    assert [t for t, _ in series] == sorted(t for t, _ in series) and len(series) == 4
    assert series[-1][1][0] > 0.5  # the drawer's own model wins
    assert replay_learning(rec, DRAWER, np.zeros((0, 7))) == 0
