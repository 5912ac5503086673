"""What the tasks record (detected handles, reconstructed parts) and the live sinks
(``--rerun-connect``, ``--rerun-spawn``), read back with rerun's own reader.

The live sinks are tested against the real ``rerun`` CLI shipped with rerun-sdk, started on
loopback with ``--save FILE``: it hosts the gRPC proxy an SDK (or a spawned viewer) listens
on and writes what it receives to a file, with no viewer window. Each test stops every
process it started (the ``rerun`` wrapper and the binary it runs) and shows none is left.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from articulation import Pose
from knowledge import ArticulatedObjectRecord, HandleRecord, SemanticMap
from mapping import ReconstructedPart
from robot_iface.cli import main
from robot_iface.tasks import handles_path, log_handles, log_reconstructed_part
from robot_iface.viz import NullRecorder, RerunRecorder, ViewerProcess
from tests.robot_iface.fakes import KinematicRobot
from tests.robot_iface.viz.helpers import FakeRerun, free_port, processes_naming, rerun_server

KITCHEN = "https://w3id.org/artimap/data/kitchen1"
DRAWER = "https://w3id.org/artimap/data/kitchen1/drawer_a"
Q0 = np.array([0.0, 0.0, 0.0, 1.0])


def _entities(rrd: Path) -> dict[str, int]:
    """Entity path -> rows, from a finished file or one a server wrote (no footer)."""
    out: dict[str, int] = {}
    for chunk in RrdReader(rrd).stream().to_chunks():
        out[str(chunk.entity_path)] = out.get(str(chunk.entity_path), 0) + chunk.num_rows
    return out


def _drawer_part() -> ReconstructedPart:
    """A drawer front as seen by the camera: a 0.4 x 0.15 m plane, grasp frame."""
    y, z = np.meshgrid(np.linspace(-0.2, 0.2, 27), np.linspace(-0.075, 0.075, 11))
    x = np.full(y.size, 0.04)
    return ReconstructedPart.from_points(np.column_stack([z.ravel(), y.ravel(), x]))


def test_tasks_record_detected_handles_and_the_reconstructed_part(tmp_path: Path) -> None:
    robot = KinematicRobot()
    obj = ArticulatedObjectRecord(
        DRAWER, "drawer", KITCHEN, Pose(np.array([1.0, 0.0, 0.7]), Q0), np.array([0.5, 0.2, 0.5])
    )
    handle = Pose(np.array([1.04, 0.0, 0.72]), Q0)
    grasp = Pose(np.array([1.3, 0.0, 0.72]), np.array([0.5, 0.5, 0.5, 0.5]))
    rrd = tmp_path / "task.rrd"
    with RerunRecorder("test", rrd=rrd) as rec:
        log_handles(rec, robot, DRAWER, [handle, handle])
        log_reconstructed_part(rec, robot, obj, _drawer_part(), grasp)
    ents = _entities(rrd)
    assert handles_path(DRAWER) == "detections/handles/drawer_a"
    assert "/detections/handles/drawer_a" in ents, sorted(ents)
    assert "/map/kitchen1/drawer_a/part" in ents, sorted(ents)
    assert "/map/kitchen1/drawer_a/part/mesh" in ents, sorted(ents)
    # no recorder, or one that records nothing: nothing happens, nothing fails
    log_handles(None, robot, DRAWER, [handle])
    log_reconstructed_part(NullRecorder(), robot, obj, _drawer_part(), grasp)


def test_handle_candidates_and_fronts_go_under_the_object(tmp_path: Path) -> None:
    from mapping import HandleDetection
    from robot_iface.eval._fronts import front_from_prior

    X_front = Pose(np.array([1.0, 0.0, 0.7]), Q0)
    front = front_from_prior(X_front, (0.5, 0.2))
    dets = [
        HandleDetection(
            Pose(np.array([1.04, 0.0, 0.72]), Q0), "bar", 0.14, 0.02, False, 0.9,
            np.zeros((0, 3)), front,
        ),
        HandleDetection(
            Pose(np.array([1.04, 0.15, 0.6]), Q0), "knob", 0.03, 0.03, True, 0.4,
            np.zeros((0, 3)), front,
        ),
    ]  # fmt: skip
    rrd = tmp_path / "cands.rrd"
    with RerunRecorder("test", rrd=rrd) as rec:
        rec.set_time(1.0)
        rec.log_handle_candidates(DRAWER, KITCHEN, dets, [front], chosen=dets[0])
    ents = _entities(rrd)
    base = "/map/kitchen1/drawer_a/detected"
    for path in (f"{base}/handles", f"{base}/handles/chosen", f"{base}/fronts"):
        assert path in ents, (path, sorted(ents))
    labels = _labels(rrd, f"{base}/handles")
    assert "chosen bar (geometric, 0.90)" in labels, labels
    assert "knob (specular, 0.40)" in labels, labels
    assert ents[f"{base}/handles"] == 1  # one row: 3 arrows per candidate


def _labels(rrd: Path, path: str) -> list[str]:
    out: list[str] = []
    for chunk in RrdReader(rrd).stream().to_chunks():
        if str(chunk.entity_path) != path:
            continue
        table = chunk.to_record_batch()
        for name in table.schema.names:
            if name.endswith("labels") or name.endswith("Text") or "label" in name.lower():
                for cell in table.column(name).to_pylist():
                    out += [str(v) for v in (cell or [])]
    return out


@pytest.fixture
def stored_map(tmp_path: Path) -> Iterator[str]:
    store = str(tmp_path / "map")
    smap = SemanticMap.open(store)
    smap.init()
    smap.add(
        ArticulatedObjectRecord(
            DRAWER,
            "drawer",
            KITCHEN,
            Pose(np.array([1.0, 0.0, 0.7]), Q0),
            np.array([0.5, 0.2, 0.5]),
        ),
        HandleRecord(DRAWER + "/handle", DRAWER, "bar", Pose(np.array([1.04, 0.0, 0.72]), Q0)),
    )
    smap.close()
    yield store


def _wait_for(rrd: Path, path: str, timeout_s: float = 30.0) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if rrd.exists() and rrd.stat().st_size:
            try:
                if path in _entities(rrd):
                    return
            except (OSError, RuntimeError, ValueError):
                pass  # caught mid-write: read again
        time.sleep(0.2)


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_rerun_connect_streams_to_a_running_server(
    tmp_path: Path, stored_map: str, capsys: pytest.CaptureFixture[str]
) -> None:
    saved = tmp_path / "received.rrd"
    with rerun_server(tmp_path, saved) as port:
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        assert main(["viz", "--map", stored_map, "--rerun-connect", url]) == 0
        assert url in capsys.readouterr().out
        _wait_for(saved, "/map/kitchen1/drawer_a/handle")
    assert processes_naming(str(tmp_path)) == [], "the rerun server is left running"
    ents = _entities(saved)
    assert "/map/kitchen1/drawer_a/front" in ents, sorted(ents)
    assert "/map/kitchen1/drawer_a/handle" in ents, sorted(ents)


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_rerun_spawn_starts_the_viewer_and_streams_to_it(
    tmp_path: Path,
    stored_map: str,
    fake_rerun: FakeRerun,
    capsys: pytest.CaptureFixture[str],
) -> None:
    # `rerun` on the PATH is the viewer the recorder spawns; here a stand-in for the real CLI
    # that saves to a file instead of opening a window (no display in the tests)
    port = free_port()
    try:
        assert main(["viz", "--map", stored_map, "--rerun-spawn", str(port)]) == 0
        pid = fake_rerun.pid()
        assert pid is not None, "the rerun executable on the PATH was not started"
        # the command leaves its viewer open for the person watching, and says which it is
        assert f"pid {pid}" in capsys.readouterr().out
        _wait_for(fake_rerun.saved, "/map/kitchen1/drawer_a/handle")
        assert ViewerProcess.of(pid).running()
    finally:
        pid = fake_rerun.pid()
        if pid is not None:
            assert ViewerProcess.of(pid).stop()
    assert processes_naming(str(tmp_path)) == [], "the spawned viewer is left running"
    ents = _entities(fake_rerun.saved)
    assert "/map/kitchen1/drawer_a/handle" in ents, sorted(ents)
