"""Reconstructed parts: where the part frame was (pose, configuration, model) and the mesh
file round-trip through the embedded and the in-memory store; bad placements are refused
by the records and by the SHACL shapes, and the map is left unchanged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from articulation import Pose
from articulation.errors import InvalidInputError, ShapeViolationError
from knowledge import PartRecord, SemanticMap
from tests.knowledge.conftest import EX, drawer, prismatic, snapshot

CHECKSUM = "sha256:" + "ab" * 32
MESH_SUM = "sha256:" + "cd" * 32
DRAWER = EX + "drawer1"
PART = DRAWER + "/part/1"
PREFIX = "PREFIX am: <https://w3id.org/artimap#>\n"


def _part(**kw: object) -> PartRecord:
    fields: dict[str, object] = {
        "pose": Pose.from_xyz_rpy((1.3, 0.5, 0.72), (0.2, -0.1, 1.4)),
        "configuration": 0.125,
        "model": DRAWER + "/model/1",
        "mesh_file": "parts/p1.mesh.ply",
        "mesh_checksum": MESH_SUM,
    }
    fields.update(kw)
    return PartRecord(
        PART, DRAWER, "parts/p1.cloud.ply", CHECKSUM, 120, (0, 0, 0), (0.4, 0.2, 0.05), **fields
    )  # type: ignore[arg-type]


@pytest.fixture(params=["memory", "embedded"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    return "memory:" if request.param == "memory" else str(tmp_path / "map")


def test_part_placement_round_trips(store: str) -> None:
    part = _part()
    m = SemanticMap.open(store)
    try:
        m.put(drawer(), prismatic(DRAWER), part, robot="r1")
        if store != "memory:":  # the embedded store: read back after reopening it
            m.close()
            m = SemanticMap.open(store, create=False)
        [got] = m.parts_of(DRAWER)
        assert m.validate() == []
    finally:
        m.close()
    assert got.pose is not None and part.pose is not None
    assert np.array_equal(got.pose.position, part.pose.position)
    assert np.array_equal(got.pose.quaternion, part.pose.quaternion)
    assert got.configuration == 0.125 and got.model == DRAWER + "/model/1"
    assert (got.mesh_file, got.mesh_checksum, got.frame) == ("parts/p1.mesh.ply", MESH_SUM, "map")
    assert (got.file, got.checksum, got.point_count) == ("parts/p1.cloud.ply", CHECKSUM, 120)
    assert np.array_equal(got.bbox_max, [0.4, 0.2, 0.05])


def test_a_part_without_placement_still_loads_and_rewriting_drops_the_old_one(
    smap: SemanticMap,
) -> None:
    smap.put(drawer(), prismatic(DRAWER), _part(), robot="r1")
    # an older map's part: none of the new fields (and rewriting removes them)
    old = PartRecord(PART, DRAWER, "p.ply", CHECKSUM, 7, (0, 0, 0), (1, 1, 1))
    smap.put(old)
    [got] = smap.parts_of(DRAWER)
    assert (got.pose, got.configuration, got.model, got.mesh_file) == (None, None, None, None)
    res = smap.query(f"SELECT ?s WHERE {{ ?s ?p ?o FILTER (STRSTARTS(STR(?s), '{PART}/frame')) }}")
    assert not res["results"]["bindings"], "the old frame pose node is gone"
    assert smap.validate() == []


def test_records_refuse_bad_placements() -> None:
    with pytest.raises(InvalidInputError, match=r"part pose must be an articulation\.Pose"):
        _part(pose=(1.0, 0.0, 0.0))
    with pytest.raises(InvalidInputError, match="part configuration must be finite"):
        _part(configuration=float("nan"))
    with pytest.raises(InvalidInputError, match="needs the part pose"):
        _part(pose=None)
    with pytest.raises(InvalidInputError, match="needs the part configuration"):
        _part(configuration=None)
    with pytest.raises(InvalidInputError, match="mesh_file and mesh_checksum go together"):
        _part(mesh_checksum=None)
    with pytest.raises(InvalidInputError, match="finite"):
        Pose((float("nan"), 0.0, 0.0))


@pytest.mark.parametrize(
    ("triples", "shape"),
    [
        # a NaN position in the part's frame pose
        (
            '<{p}/frame-pose> am:x "NaN"^^xsd:double .',
            "PoseFiniteShape",
        ),
        # an infinite quaternion entry
        ('<{p}/frame-pose> am:qw "INF"^^xsd:double .', "PoseFiniteShape"),
        # a configuration that is not a number, and one that is NaN
        ('<{p}> am:partConfiguration "open" .', "PartPlacementShape"),
        ('<{p}> am:partConfiguration "NaN"^^xsd:double .', "PartPlacementFiniteShape"),
        # the frame pose is not a pose; the model is not a model
        ("<{p}> am:partFramePose <{o}> .", "PartPlacementShape"),
        ("<{p}> am:partModel <{o}> .", "PartPlacementShape"),
        ('<{p}> am:meshChecksum "md5:00" .', "PartPlacementShape"),
    ],
)
def test_shacl_rejects_a_bad_placement_and_changes_nothing(
    smap: SemanticMap, triples: str, shape: str
) -> None:
    smap.put(drawer(), prismatic(DRAWER), _part(), robot="r1")
    before = snapshot(smap)
    bad = triples.format(p=PART, o=DRAWER)
    subject, predicate = bad.split()[:2]
    update = (
        PREFIX
        + "PREFIX xsd: <http://www.w3.org/2001/XMLSchema#>\n"
        + f"DELETE {{ {subject} {predicate} ?old }} INSERT {{ {bad} }} "
        + f"WHERE {{ OPTIONAL {{ {subject} {predicate} ?old }} }}"
    )
    with pytest.raises(ShapeViolationError, match=shape):
        smap.sparql_update(update)
    assert snapshot(smap) == before


def test_a_configuration_without_its_frame_pose_is_refused(smap: SemanticMap) -> None:
    smap.put(drawer(), PartRecord(PART, DRAWER, "p.ply", CHECKSUM, 7, (0, 0, 0), (1, 1, 1)))
    before = snapshot(smap)
    with pytest.raises(ShapeViolationError, match="needs the part's frame pose"):
        smap.sparql_update(
            PREFIX
            + f'INSERT DATA {{ <{PART}> am:partConfiguration "0.1"^^<http://www.w3.org/2001/XMLSchema#double> }}'
        )
    assert snapshot(smap) == before
