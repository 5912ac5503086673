"""``artimap viz --map`` draws the stored reconstructed parts: read back with rerun's own
reader (``rerun.chunk.RrdReader``), each object's latest part is at ``.../part`` (and its
mesh at ``.../part/mesh``) placed in the world at the object's current configuration."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from articulation import Pose
from knowledge import (
    ArticulatedObjectRecord,
    EpisodeRecord,
    ModelRecord,
    PartRecord,
    PrismaticParameters,
    RevoluteParameters,
    SemanticMap,
)
from mapping import ReconstructedPart, save_part
from robot_iface.cli import main
from robot_iface.tasks import record_to_model
from robot_iface.viz import render_map

KITCHEN = "https://w3id.org/artimap/data/kitchen1"
DRAWER = KITCHEN + "/drawer_a"
DOOR = KITCHEN + "/door_b"
OLD = KITCHEN + "/drawer_old"
Q0 = np.array([0.0, 0.0, 0.0, 1.0])
T0 = datetime(2026, 3, 1, 12, 0, tzinfo=UTC)
#: the door's hinge: axis point, axis, radius, where q = 0 (closed) is
HINGE, AXIS, RADIUS, REF = (
    np.array([1.0, 1.0, 0.5]),
    np.array([0.0, 0.0, 1.0]),
    0.4,
    np.array([0.0, 1.0, 0.0]),
)


def _plate() -> ReconstructedPart:
    """A front as the camera sees it, part frame: a 0.3 x 0.15 m plane through the origin
    (the grasp), 4 cm out along x."""
    y, z = np.meshgrid(np.linspace(-0.15, 0.15, 13), np.linspace(-0.075, 0.075, 7))
    pts = np.column_stack([np.full(y.size, 0.04), y.ravel(), z.ravel()])
    return ReconstructedPart.from_points(np.vstack([[0.0, 0.0, 0.0], pts]))


def _record(iri: str, obj: str, folder: Path, **kw: object) -> PartRecord:
    part = _plate()
    files = save_part(part, folder, iri.rsplit("/", 1)[-1])
    return PartRecord(
        iri,
        obj,
        files.cloud_path.resolve().as_uri(),
        "sha256:" + files.cloud_sha256,
        part.point_count,
        part.bbox_min,
        part.bbox_max,
        mesh_file=files.mesh_path.resolve().as_uri(),
        mesh_checksum="sha256:" + files.mesh_sha256,
        **kw,  # type: ignore[arg-type]
    )


def _episode(obj: str, n: int, q: float) -> EpisodeRecord:
    start = T0 + timedelta(minutes=n)
    return EpisodeRecord(
        f"{obj}/episode/{n}", obj, "open", "r1", start, start + timedelta(seconds=20),
        "succeeded", None, q,
    )  # fmt: skip


def _write_map(store: str, folder: Path) -> dict[str, Pose]:
    """A drawer (prismatic along +x, last left open at 0.3 m; its part recorded at 0.1 m),
    a door (revolute, never operated: drawn closed; its part recorded at 0.6 rad) and a
    drawer whose part predates placement. Returns the frame poses the parts were
    recorded at."""
    drawer_model = ModelRecord(
        DRAWER + "/model/1", DRAWER, "prismatic",
        PrismaticParameters(np.array([1.3, 0.0, 0.72]), np.array([1.0, 0.0, 0.0])),
        (0.0, 0.4), "learned",
    )  # fmt: skip
    door_model = ModelRecord(
        DOOR + "/model/1", DOOR, "revolute",
        RevoluteParameters(HINGE, AXIS, RADIUS, reference_direction=REF), (0.0, 1.5), "learned",
    )  # fmt: skip
    X_drawer = Pose(np.array([1.4, 0.0, 0.72]), np.array([0.5, 0.5, 0.5, 0.5]))
    X_door = record_to_model(door_model).forward(0.6)
    objects = [
        ArticulatedObjectRecord(o, k, KITCHEN, Pose(np.array([1.0, y, 0.7]), Q0), np.full(3, 0.4))
        for o, k, y in ((DRAWER, "drawer", 0.0), (DOOR, "cabinet_door", 1.0), (OLD, "drawer", 2.0))
    ]
    with SemanticMap.open(store) as smap:
        smap.put(*objects, drawer_model, door_model, robot="r1")
        # the drawer: an older part (after the drawn one in IRI order), then the one drawn
        smap.put(_record(DRAWER + "/part/9", DRAWER, folder, pose=Pose(np.zeros(3), Q0),
                         configuration=0.0))  # fmt: skip
        smap.put(
            _record(DRAWER + "/part/1", DRAWER, folder, pose=X_drawer, configuration=0.1,
                    model=drawer_model.iri),
            _episode(DRAWER, 1, 0.4), _episode(DRAWER, 2, 0.3),
        )  # fmt: skip
        smap.put(_record(DOOR + "/part/1", DOOR, folder, pose=X_door, configuration=0.6))
        old = _record(OLD + "/part/1", OLD, folder)
        smap.put(PartRecord(old.iri, OLD, old.file, old.checksum, 5, np.zeros(3), np.ones(3)))
    return {"drawer": X_drawer, "door": X_door}


def _column(rrd: Path, entity: str, column: str) -> list[np.ndarray]:
    """Every row of ``column`` logged at ``entity``, as arrays."""
    out = []
    for chunk in RrdReader(rrd).store().stream().to_chunks():
        if str(chunk.entity_path) != entity:
            continue
        batch = chunk.to_record_batch()
        if column in batch.schema.names:
            out += [np.array(v, dtype=float) for v in batch.column(column).to_pylist() if v]
    return out


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Pose]]:
    tmp = tmp_path_factory.mktemp("viz_parts")
    store = str(tmp / "map")
    poses = _write_map(store, tmp / "map.parts")
    rrd = tmp / "map.rrd"
    assert main(["viz", "--map", store, "--rrd", str(rrd)]) == 0
    return rrd, poses


def test_the_drawer_part_is_drawn_where_the_drawer_was_left(
    recording: tuple[Path, dict[str, Pose]],
) -> None:
    rrd, poses = recording
    [points] = _column(rrd, "/map/kitchen1/drawer_a/part", "Points3D:positions")
    # recorded at 0.1 m, the drawer was last left at 0.3 m: 0.2 m further along +x
    expected = poses["drawer"].transform_points(_plate().points_object) + np.array([0.2, 0.0, 0.0])
    assert points.shape == expected.shape
    assert np.allclose(points, expected, atol=1e-5)
    [vertices] = _column(rrd, "/map/kitchen1/drawer_a/part/mesh", "Mesh3D:vertex_positions")
    assert len(vertices) >= 3
    assert np.allclose(vertices.min(axis=0), expected.min(axis=0), atol=1e-4)
    assert np.allclose(vertices.max(axis=0), expected.max(axis=0), atol=1e-4)


def test_the_door_part_is_drawn_closed_on_its_hinge(
    recording: tuple[Path, dict[str, Pose]],
) -> None:
    rrd, _ = recording
    [points] = _column(rrd, "/map/kitchen1/door_b/part", "Points3D:positions")
    # the part frame's origin (the grasp, a point of the part) is on the circle where the
    # closed door's handle is: hinge + radius * reference direction
    assert np.allclose(points[0], HINGE + RADIUS * REF, atol=1e-5)
    assert np.allclose(np.linalg.norm(points[:, :2] - HINGE[:2], axis=1).min(), RADIUS, atol=0.05)


def test_a_part_without_a_frame_pose_is_skipped_with_a_log_line(
    recording: tuple[Path, dict[str, Pose]],
) -> None:
    rrd, _ = recording
    entities = {str(c.entity_path) for c in RrdReader(rrd).store().stream().to_chunks()}
    assert "/map/kitchen1/drawer_old/front" in entities
    assert not any(e.startswith("/map/kitchen1/drawer_old/part") for e in entities)
    lines = [
        text
        for chunk in RrdReader(rrd).store().stream().to_chunks()
        if str(chunk.entity_path) == "/log"
        for text in chunk.to_record_batch().column("TextLog:text").to_pylist()
    ]
    assert any("drawer_old" in str(t) and "frame pose is not in the map" in str(t) for t in lines)


def test_a_part_file_that_changed_is_not_drawn(tmp_path: Path) -> None:
    with SemanticMap.open("memory:") as smap:
        rec = _record(DRAWER + "/part/1", DRAWER, tmp_path, pose=Pose(np.ones(3), Q0))
        smap.put(
            ArticulatedObjectRecord(DRAWER, "drawer", KITCHEN, Pose(np.zeros(3), Q0), np.ones(3)),
            rec,
        )
        Path(rec.file.removeprefix("file://")).write_bytes(b"ply\nformat ascii 1.0\nend_header\n")
        rrd = tmp_path / "m.rrd"
        render_map(smap, rrd)
    assert not _column(rrd, "/map/kitchen1/drawer_a/part", "Points3D:positions")
    # a part without a model or configuration is drawn where it was recorded
    with SemanticMap.open("memory:") as smap:
        rec = _record(DRAWER + "/part/2", DRAWER, tmp_path, pose=Pose(np.ones(3), Q0))
        smap.put(
            ArticulatedObjectRecord(DRAWER, "drawer", KITCHEN, Pose(np.zeros(3), Q0), np.ones(3)),
            rec,
        )
        render_map(smap, rrd)
    [points] = _column(rrd, "/map/kitchen1/drawer_a/part", "Points3D:positions")
    assert np.allclose(points, _plate().points_object + 1.0, atol=1e-5)


def test_viz_reads_a_store_another_user_holds(tmp_path: Path) -> None:
    store = str(tmp_path / "map")
    _write_map(store, tmp_path / "map.parts")
    rrd = tmp_path / "held.rrd"
    with SemanticMap.open(store, create=False) as holder:  # e.g. ``artimap serve``
        assert main(["viz", "--map", store, "--rrd", str(rrd)]) == 0
        assert len(holder.parts_of(DRAWER)) == 2
    [points] = _column(rrd, "/map/kitchen1/drawer_a/part", "Points3D:positions")
    assert len(points) == _plate().point_count
