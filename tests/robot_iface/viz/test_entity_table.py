"""docs/interfaces.md's rerun entity table matches what the recorder writes: one call of
every ``Recorder`` method, read back with rerun's reader, gives exactly the table's paths."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader

from articulation import Pose
from knowledge import ArticulatedObjectRecord, HandleRecord
from mapping import HandleDetection
from robot_iface.eval._fronts import front_from_prior
from robot_iface.robot import BasePose, CameraIntrinsics, RGBDFrame
from robot_iface.tasks import handles_path
from robot_iface.viz import RerunRecorder
from tests.robot_iface.viz.test_recorder import DRAWER, KITCHEN, Q0, _map

DOC = Path(__file__).resolve().parents[3] / "docs" / "interfaces.md"


def _table_patterns() -> dict[str, re.Pattern[str]]:
    """Each path of the rerun entity table -> a pattern matching the logged paths."""
    text = DOC.read_text()
    table = text[text.index("Entity paths mirror the map:") :].split("\n\n")[1]
    out: dict[str, re.Pattern[str]] = {}
    for row in table.splitlines()[2:]:
        cell = row.split("|")[1]
        paths = [p for p in re.findall(r"`([^`]+)`", cell) if "(" not in p]
        first = paths[0]
        for path in paths:
            if path.startswith(".../"):  # relative to the object: map/{kitchen}/{object}
                path = first[: first.index("{object}") + len("{object}")] + path[3:]
            regex = re.escape(path)
            regex = regex.replace(r"\{kitchen\}", "[^/]+").replace(r"\{object\}", "[^/]+")
            regex = regex.replace(r"\{rigid,prismatic,revolute\}", "(rigid|prismatic|revolute)")
            regex = re.sub(r"_1$|_2$", r"_\\d+", regex)
            out[path] = re.compile(f"/{regex}")
    return out


def _every_method(rrd: Path, rng: np.random.Generator) -> None:
    k = CameraIntrinsics(fx=50.0, fy=50.0, cx=16.0, cy=12.0, width=32, height=24)
    frame = RGBDFrame(
        rng.integers(0, 255, (24, 32, 3), dtype=np.uint8),
        np.full((24, 32), 1.5, dtype=np.float32),
        k,
        Pose(np.array([0.0, 0.0, 1.4]), Q0),
    )
    front = front_from_prior(Pose(np.array([1.0, 0.0, 0.7]), Q0), (0.5, 0.2))
    det = HandleDetection(
        Pose(np.array([1.04, 0.0, 0.72]), Q0), "bar", 0.14, 0.02, True, 0.9, np.zeros((0, 3)), front
    )
    two_handles = ArticulatedObjectRecord(
        KITCHEN + "/two", "drawer", KITCHEN, Pose(np.array([1.0, 2.0, 0.7]), Q0), np.ones(3) * 0.4
    )
    handles = [
        HandleRecord(f"{two_handles.iri}/h{i}", two_handles.iri, "bar", Pose(np.ones(3) * i, Q0))
        for i in range(3)
    ]
    with RerunRecorder("test", rrd=rrd) as rec:
        rec.set_time(0.5)
        rec.log_map(_map())
        rec.log_object(two_handles, handles)
        rec.log_learning(
            DRAWER,
            rng.normal(size=(5, 3)),
            model_points=rng.normal(size=(4, 3)),
            posterior={"rigid": 0.1, "prismatic": 0.8, "revolute": 0.1},
            force_n=12.0,
        )
        rec.log_robot(BasePose(0.1, 0.0, 0.2), Pose(np.array([1.0, 0.0, 0.8]), Q0))
        rec.log_camera(frame)
        rec.log_cloud(frame.point_cloud())
        rec.log_detections([det.X_world_handle], path=handles_path(DRAWER))
        rec.log_handle_candidates(DRAWER, KITCHEN, [det], [front], chosen=det)
        vertices = rng.normal(size=(4, 3))
        rec.log_part(DRAWER, KITCHEN, vertices, mesh=(vertices, np.array([[0, 1, 2], [1, 2, 3]])))
        rec.log_text("drawer_a: explore succeeded")


def test_the_docs_entity_table_is_what_the_recorder_writes(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    rrd = tmp_path / "all.rrd"
    _every_method(rrd, rng)
    logged = {str(c.entity_path) for c in RrdReader(rrd).store().stream().to_chunks()}
    logged.discard("/__properties")  # rerun's own recording properties
    patterns = _table_patterns()
    assert len(patterns) >= 20, sorted(patterns)
    undocumented = sorted(p for p in logged if not any(r.fullmatch(p) for r in patterns.values()))
    assert not undocumented, f"logged but not in docs/interfaces.md: {undocumented}"
    unwritten = sorted(d for d, r in patterns.items() if not any(r.fullmatch(p) for p in logged))
    assert not unwritten, f"in docs/interfaces.md but never logged: {unwritten}"
