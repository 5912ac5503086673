"""SemanticMap: typed writes and reads, round trips, SHACL guard, provenance, named queries."""

from __future__ import annotations

from datetime import timedelta

import numpy as np
import pytest
from rdflib import Graph, URIRef
from rdflib.namespace import PROV

from articulation import Pose
from articulation.errors import InvalidInputError, NotFoundError, ShapeViolationError
from knowledge import (
    ARTIMAP,
    DoorFeaturesRecord,
    EpisodeRecord,
    HandleRecord,
    KitchenRecord,
    ModelRecord,
    PartRecord,
    RevoluteParameters,
    RigidParameters,
    SemanticMap,
)
from tests.knowledge.conftest import (
    EX,
    KITCHEN,
    T0,
    door,
    drawer,
    episode,
    handle,
    prismatic,
    revolute,
    snapshot,
)

CHECKSUM = "sha256:" + "ab" * 32


def _same_pose(a: Pose | None, b: Pose | None) -> bool:
    assert a is not None and b is not None
    return bool(a.isclose(b))


# round trips -------------------------------------------------------------------------------
def test_object_round_trip(smap: SemanticMap) -> None:
    rec = drawer()
    smap.add(rec)
    got = smap.get_object(rec.iri)
    assert got.kind == "drawer" and got.kitchen == KITCHEN and got.label == "drawer1"
    assert _same_pose(got.pose, rec.pose)
    assert got.size is not None and np.array_equal(got.size, rec.size)
    assert smap.get_kitchen(KITCHEN).iri == KITCHEN  # created with the object


def test_handle_round_trip(smap: SemanticMap) -> None:
    smap.add(drawer())
    rec = handle(EX + "drawer1", "knob")
    smap.add(rec)
    for got in (smap.get_handle(rec.iri), smap.handle_of(EX + "drawer1")):
        assert got.kind == "knob" and got.object == EX + "drawer1"
        assert got.specular is False and got.length == 0.3
        assert _same_pose(got.pose, rec.pose)


@pytest.mark.parametrize("make", [prismatic, revolute])
def test_model_round_trip(smap: SemanticMap, make) -> None:  # type: ignore[no-untyped-def]
    smap.add(door())
    rec = make(EX + "door1")
    smap.add(rec)
    got = smap.get_model(rec.iri)
    assert got.kind == rec.kind and got.source == rec.source and got.range == rec.range
    assert type(got.parameters) is type(rec.parameters)
    for name in (
        "origin",
        "direction",
        "rotation",
        "axis_point",
        "axis_direction",
        "grasp_rotation",
        "reference_direction",
    ):
        if hasattr(rec.parameters, name):
            assert np.array_equal(getattr(got.parameters, name), getattr(rec.parameters, name))
    if rec.quality is not None:
        assert got.quality is not None
        assert (got.quality.posterior, got.quality.inlier_ratio, got.quality.n_poses) == (
            rec.quality.posterior,
            rec.quality.inlier_ratio,
            rec.quality.n_poses,
        )


def test_rigid_model_round_trip(smap: SemanticMap) -> None:
    smap.add(drawer())
    pose = Pose.from_xyz_rpy((1.0, 2.0, 3.0), (0.1, 0.2, 0.3))
    rec = ModelRecord(EX + "m", EX + "drawer1", "rigid", RigidParameters(pose), None, "learned")
    smap.add(rec)
    got = smap.get_model(rec.iri)
    assert isinstance(got.parameters, RigidParameters) and got.parameters.pose.isclose(pose)
    assert got.range is None


def test_part_door_features_episode_round_trip(smap: SemanticMap) -> None:
    smap.add(door())
    part = PartRecord(
        EX + "part1", EX + "door1", "parts/door1.ply", CHECKSUM, 1234, (0, 0, 0), (0.5, 0.7, 0.02)
    )
    feats = DoorFeaturesRecord(EX + "door1", 0.7, 0.5, 1.2, 0.2, -0.1)
    ep = episode(EX + "door1", 1, "failed", "too_heavy_at_start")
    smap.add(part, feats, ep)
    [got_part] = smap.parts_of(EX + "door1")
    assert (got_part.file, got_part.checksum, got_part.point_count) == (
        "parts/door1.ply",
        CHECKSUM,
        1234,
    )
    assert np.array_equal(got_part.bbox_max, [0.5, 0.7, 0.02])
    got_feats = smap.door_features(EX + "door1")
    assert got_feats is not None and np.array_equal(got_feats.as_array(), feats.as_array())
    assert smap.all_door_features()[0].object == EX + "door1"
    got_ep = smap.get_episode(ep.iri)
    assert (got_ep.action, got_ep.robot, got_ep.outcome, got_ep.failure_mode) == (
        "explore",
        "r1",
        "failed",
        "too_heavy_at_start",
    )
    assert got_ep.start == ep.start and got_ep.end == ep.end
    assert got_ep.configuration_reached == 0.3
    assert [e.iri for e in smap.episodes(EX + "door1")] == [ep.iri]


# add / update / put -------------------------------------------------------------------------
def test_add_twice_and_update_missing_are_errors(smap: SemanticMap) -> None:
    smap.add(drawer())
    before = snapshot(smap)
    with pytest.raises(InvalidInputError, match="already in the map"):
        smap.add(drawer())
    with pytest.raises(NotFoundError, match="not in the map"):
        smap.update(drawer("nope"))
    assert snapshot(smap) == before


def test_update_replaces_the_record(smap: SemanticMap) -> None:
    smap.add(drawer())
    smap.update(drawer(x=3.0))
    got = smap.get_object(EX + "drawer1")
    assert got.pose is not None and got.pose.position[0] == 3.0
    # the old pose triples are gone: exactly one x on the pose node
    res = smap.query(
        "SELECT ?x WHERE { ?o <https://w3id.org/artimap#hasPose>/<https://w3id.org/artimap#x> ?x }"
    )
    assert isinstance(res, dict) and len(res["results"]["bindings"]) == 1


def test_new_model_becomes_current_and_history_is_kept(smap: SemanticMap) -> None:
    smap.add(door())
    smap.put(revolute(EX + "door1", 1))
    smap.put(revolute(EX + "door1", 2, radius=0.5))
    current = smap.current_model(EX + "door1")
    assert current is not None and current.iri == EX + "door1/model/2"
    assert isinstance(current.parameters, RevoluteParameters) and current.parameters.radius == 0.5
    assert [m.iri for m in smap.models_of(EX + "door1")] == [
        EX + "door1/model/1",
        EX + "door1/model/2",
    ]
    assert smap.validate() == []


def test_records_validate_types() -> None:
    with pytest.raises(InvalidInputError, match="object kind"):
        drawer().__class__(EX + "x", "sofa", KITCHEN, None, None)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="timezone-aware"):
        EpisodeRecord(EX + "e", EX + "o", "open", "r1", T0.replace(tzinfo=None), T0, "succeeded")
    with pytest.raises(InvalidInputError, match="revolute parameters"):
        ModelRecord(
            EX + "m", EX + "o", "revolute", RigidParameters(Pose((0, 0, 0))), None, "learned"
        )
    with pytest.raises(InvalidInputError, match="finite"):
        HandleRecord(EX + "h", EX + "o", "bar", None, length=float("nan"))


# SHACL guard ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("record", "shape"),
    [
        (lambda: revolute(EX + "door1", radius=-0.1), "RevoluteCommonShape"),
        (
            lambda: ModelRecord(
                EX + "door1/model/9",
                EX + "door1",
                "revolute",
                RevoluteParameters((0, 0, 0), (0.0, 0.5, 1.0), 0.4),
                (0.0, 1.0),
                "learned",
            ),
            "RevoluteUnitAxisShape",
        ),
        (
            lambda: ModelRecord(
                EX + "door1/model/9",
                EX + "door1",
                "revolute",
                RevoluteParameters((0, 0, 0), (0.0, 0.0, 1.0), 0.4),
                (1.0, 0.5),
                "learned",
            ),
            "RangeShape",
        ),
        (lambda: prismatic(EX + "nowhere"), "ModelCommonShape"),
        (lambda: handle(EX + "nowhere"), "HandleStrictShape"),
        (lambda: episode(EX + "door1", 1, "failed", None), "EpisodeFailureModeShape"),
        (lambda: episode(EX + "door1", 1, "succeeded", "locked"), "EpisodeFailureModeShape"),
        (
            lambda: EpisodeRecord(
                EX + "e", EX + "door1", "open", "r1", T0, T0 - timedelta(seconds=1), "succeeded"
            ),
            "EpisodeShape",
        ),
        (
            lambda: PartRecord(EX + "p", EX + "door1", "a.ply", "md5:00", 3, (0, 0, 0), (1, 1, 1)),
            "PartShape",
        ),
        (lambda: DoorFeaturesRecord(EX + "door1", -0.7, 0.5, 1.2, 0.2, 0.1), "DoorFeaturesShape"),
        (
            lambda: door().__class__(EX + "door2", "cabinet_door", KITCHEN, None, None),
            "ObjectStrictShape",
        ),
    ],
)
def test_shacl_rejects_and_leaves_the_store_unchanged(
    smap: SemanticMap, record, shape: str
) -> None:  # type: ignore[no-untyped-def]
    smap.add(door())
    before = snapshot(smap)
    with pytest.raises(ShapeViolationError, match=shape) as info:
        smap.put(record())
    assert "map unchanged" in str(info.value)
    assert snapshot(smap) == before


def test_a_rejected_batch_writes_nothing(smap: SemanticMap) -> None:
    before = snapshot(smap)
    with pytest.raises(ShapeViolationError):
        smap.add(drawer(), handle(EX + "drawer1"), revolute(EX + "drawer1", radius=-1.0))
    assert snapshot(smap) == before
    assert smap.objects_by_kind() == []


def test_sparql_update_is_shacl_checked(smap: SemanticMap) -> None:
    smap.add(drawer())
    before = snapshot(smap)
    with pytest.raises(ShapeViolationError, match="PoseUnitQuaternionShape"):
        smap.sparql_update(
            "PREFIX am: <https://w3id.org/artimap#> "
            "DELETE DATA { <" + EX + "drawer1/pose> am:qw 1.0e0 } ; "
            "INSERT DATA { <" + EX + "drawer1/pose> am:qw 0.5e0 }"
        )
    with pytest.raises(ShapeViolationError, match="PoseUnitQuaternionShape"):
        smap.sparql_update(
            "PREFIX am: <https://w3id.org/artimap#> "
            "DELETE { ?p am:qw ?w } INSERT { ?p am:qw 0.5e0 } WHERE { ?p am:qw ?w }"
        )
    with pytest.raises(InvalidInputError, match="malformed"):
        smap.sparql_update("INSERT DATTA { }")
    assert snapshot(smap) == before
    # a valid general update goes through and is recorded
    smap.sparql_update(
        "PREFIX am: <https://w3id.org/artimap#> "
        'DELETE { ?o am:label ?l } INSERT { ?o am:label "renamed" } WHERE { ?o am:label ?l }',
        robot="r7",
    )
    assert smap.get_object(EX + "drawer1").label == "renamed"


def test_blank_nodes_are_skolemized(smap: SemanticMap) -> None:
    smap.sparql_update(
        'INSERT DATA { <https://example.org/s> <https://example.org/p> [ <https://example.org/q> "v" ] }'
    )
    res = smap.query("SELECT ?o WHERE { <https://example.org/s> <https://example.org/p> ?o }")
    assert isinstance(res, dict)
    [row] = res["results"]["bindings"]
    assert row["o"]["type"] == "uri" and "/.well-known/genid/" in row["o"]["value"]


def test_every_write_records_provenance(smap: SemanticMap) -> None:
    smap.add(drawer(), robot="r2")
    res = smap.query(
        "PREFIX prov: <http://www.w3.org/ns/prov#> PREFIX am: <https://w3id.org/artimap#> "
        "SELECT ?o ?w ?id ?t WHERE { ?o prov:wasGeneratedBy ?w . ?w a am:MapWrite ; "
        "prov:wasAssociatedWith ?a ; prov:endedAtTime ?t . ?a am:robotId ?id }",
        {"o": URIRef(EX + "drawer1")},
    )
    assert isinstance(res, dict)
    [row] = res["results"]["bindings"]
    assert row["id"]["value"] == "r2"
    smap.update(drawer(x=2.0))  # no robot: the map's own agent; provenance replaced
    gen = smap.query(
        "SELECT ?o ?w WHERE { ?o <http://www.w3.org/ns/prov#wasGeneratedBy> ?w }",
        {"o": URIRef(EX + "drawer1")},
    )
    assert isinstance(gen, dict) and len(gen["results"]["bindings"]) == 1
    assert gen["results"]["bindings"][0]["w"]["value"] != row["w"]["value"]
    assert PROV.wasGeneratedBy  # namespace in use


# named queries -------------------------------------------------------------------------------
def _kitchen(smap: SemanticMap) -> None:
    smap.add(KitchenRecord(EX + "kitchen2", "other kitchen"))
    smap.add(drawer("d1", 1.0, 0.0), drawer("d2", 1.0, 1.0), door("c1", 3.0, 0.0))
    smap.add(
        door().__class__(
            EX + "fridge", "refrigerator", EX + "kitchen2", Pose((9.0, 9.0, 1.0)), (0.7, 1.8, 0.7)
        )
    )
    smap.add(handle(EX + "d1"), handle(EX + "c1", "lever"))


def test_nearest_object(smap: SemanticMap) -> None:
    assert smap.nearest_object((0, 0, 0)) is None
    _kitchen(smap)
    got = smap.nearest_object((1.1, 0.9, 0.7))
    assert got is not None and got.object == EX + "d2"
    assert got.distance == pytest.approx(np.hypot(0.1, 0.1))
    assert smap.nearest_object((1.1, 0.9, 0.7), frame="other") is None
    # the index follows writes
    smap.update(drawer("d2", 8.0, 8.0))
    got = smap.nearest_object((1.1, 0.9, 0.7))
    assert got is not None and got.object == EX + "d1"


def test_handle_of(smap: SemanticMap) -> None:
    _kitchen(smap)
    h = smap.handle_of(EX + "c1")
    assert h.kind == "lever" and h.pose is not None
    with pytest.raises(NotFoundError, match="no handle"):
        smap.handle_of(EX + "d2")


def test_current_model_none_when_unknown(smap: SemanticMap) -> None:
    _kitchen(smap)
    assert smap.current_model(EX + "d1") is None


def test_never_opened_and_last_failed(smap: SemanticMap) -> None:
    _kitchen(smap)
    smap.add(
        episode(EX + "d1", 1, "failed", "grasp_failed", minutes=0),
        episode(EX + "d1", 2, "succeeded", minutes=5),
        episode(EX + "d2", 3, "succeeded", minutes=0),
        episode(EX + "d2", 4, "failed", "too_heavy_during_motion", minutes=9),
        episode(EX + "c1", 5, "failed", "slipped_at_start", minutes=1),
    )
    assert smap.objects_never_opened() == [EX + "c1", EX + "fridge"]
    assert smap.objects_never_opened(kitchen=EX + "kitchen2") == [EX + "fridge"]
    failed = smap.objects_last_failed()
    assert [(f.object, f.failure_mode) for f in failed] == [
        (EX + "c1", "slipped_at_start"),
        (EX + "d2", "too_heavy_during_motion"),
    ]
    assert failed[1].episode == EX + "episode/4"
    assert smap.objects_last_failed(kitchen=EX + "kitchen2") == []


def test_objects_by_kind(smap: SemanticMap) -> None:
    _kitchen(smap)
    assert smap.objects_by_kind("drawer") == [EX + "d1", EX + "d2"]
    assert smap.objects_by_kind("refrigerator", kitchen=KITCHEN) == []
    assert smap.objects_by_kind("refrigerator", kitchen=EX + "kitchen2") == [EX + "fridge"]
    assert len(smap.objects_by_kind()) == 4
    assert [o.iri for o in smap.list_objects(kind="cabinet_door")] == [EX + "c1"]
    assert [k.iri for k in smap.list_kitchens()] == [KITCHEN, EX + "kitchen2"]
    with pytest.raises(InvalidInputError):
        smap.objects_by_kind("sofa")  # type: ignore[arg-type]


def test_named_query_bindings_are_not_injectable(smap: SemanticMap) -> None:
    _kitchen(smap)
    evil = EX + "d1> . ?x ?y ?z . <http://x"
    with pytest.raises(InvalidInputError):
        smap.handles_of(evil)
    res = smap.query("SELECT ?o ?v WHERE { ?o ?p ?v }", {"v": '" } ; DROP ALL ; #'})
    assert isinstance(res, dict) and res["results"]["bindings"] == []
    assert smap.objects_by_kind("drawer") == [EX + "d1", EX + "d2"]


# raw query -----------------------------------------------------------------------------------
def test_query_forms(smap: SemanticMap) -> None:
    _kitchen(smap)
    sel = smap.query("SELECT ?o WHERE { ?o a <https://w3id.org/artimap#Drawer> } ORDER BY ?o")
    assert isinstance(sel, dict) and sel["head"]["vars"] == ["o"]
    assert [b["o"] for b in sel["results"]["bindings"]] == [
        {"type": "uri", "value": EX + "d1"},
        {"type": "uri", "value": EX + "d2"},
    ]
    assert smap.query("ASK { ?o a <https://w3id.org/artimap#Drawer> }") == {
        "head": {},
        "boolean": True,
    }
    g = smap.query(
        "CONSTRUCT { ?o a ?k } WHERE { ?o a ?k . FILTER (?k = <https://w3id.org/artimap#Drawer>) }"
    )
    assert isinstance(g, Graph) and len(g) == 2
    onto = smap.query("ASK { GRAPH <https://w3id.org/artimap/graph/ontology> { ?c ?p ?o } }")
    assert onto == {"head": {}, "boolean": True}
    with pytest.raises(InvalidInputError, match="malformed"):
        smap.query("SELECT ?o WHERE { ?o a }")
    with pytest.raises(InvalidInputError, match="malformed"):
        smap.query("INSERT DATA { <a:b> <a:c> <a:d> }")


def test_stats_and_validate(smap: SemanticMap) -> None:
    _kitchen(smap)
    smap.put(prismatic(EX + "d1"))
    stats = smap.stats()
    assert stats["objects"] == 4 and stats["handles"] == 2 and stats["kitchens"] == 2
    assert stats["objects_by_kind"] == {"CabinetDoor": 1, "Drawer": 2, "Refrigerator": 1}
    assert stats["models_by_source"] == {"Learned": 1}
    assert smap.validate() == []
    assert str(ARTIMAP.Drawer).endswith("#Drawer")


@pytest.mark.parametrize("name", sorted(__import__("knowledge").NAMED_QUERIES))
def test_every_named_query_runs_with_its_parameters(smap: SemanticMap, name: str) -> None:
    from rdflib import XSD, Literal

    from knowledge import NAMED_QUERIES

    _kitchen(smap)
    text, params = NAMED_QUERIES[name]
    values = {
        "px": Literal("1.0", datatype=XSD.double),
        "py": Literal("0.0", datatype=XSD.double),
        "pz": Literal("0.7", datatype=XSD.double),
        "frame": Literal("map"),
        "object": URIRef(EX + "d1"),
        "kitchen": URIRef(KITCHEN),
        "class": ARTIMAP.Drawer,
        "since": Literal("2026-01-01T00:00:00+00:00", datatype=XSD.dateTime),
    }
    res = smap.query(text, {p: values[p] for p in params})
    assert isinstance(res, dict) and "results" in res


def test_all_episodes_oldest_first(smap: SemanticMap) -> None:
    _kitchen(smap)
    smap.add(episode(EX + "d1", 2, minutes=5), episode(EX + "d2", 1, minutes=1))
    assert [e.iri for e in smap.episodes()] == [EX + "episode/1", EX + "episode/2"]


def test_reference_direction_must_be_unit_and_perpendicular(smap: SemanticMap) -> None:
    smap.add(door())
    before = snapshot(smap)
    bad = ModelRecord(
        EX + "door1/model/9",
        EX + "door1",
        "revolute",
        RevoluteParameters((0, 0, 0), (0.0, 0.0, 1.0), 0.4, (0, 0, 0, 1), (0.0, 0.6, 0.8)),
        (0.0, 1.0),
        "learned",
    )
    with pytest.raises(ShapeViolationError, match="RevoluteReferenceShape"):
        smap.put(bad)
    assert snapshot(smap) == before


def test_model_from_learned_selection(smap: SemanticMap, rng: np.random.Generator) -> None:
    from articulation import NoiseModel, select_model
    from knowledge import model_from_selection

    q = np.linspace(0.0, 1.2, 60)
    radius = 0.45
    positions = np.stack([radius * np.cos(q), radius * np.sin(q), np.full_like(q, 0.8)], axis=1)
    positions += rng.normal(0.0, 0.002, positions.shape)
    sel = select_model(positions, noise=NoiseModel(0.005, 0.035), rng=rng).to_json()
    smap.add(door())
    rec = model_from_selection(EX + "door1/model/7", EX + "door1", sel)
    smap.put(rec)
    got = smap.current_model(EX + "door1")
    assert got is not None and got.kind == sel["model"] == "revolute"
    assert isinstance(got.parameters, RevoluteParameters)
    assert got.parameters.radius == pytest.approx(sel["parameters"]["radius"])
    assert got.range == pytest.approx(tuple(sel["configuration_range"]))
    assert got.quality is not None and got.quality.n_poses == sel["n_poses"]
    with pytest.raises(InvalidInputError, match="model selection"):
        model_from_selection(EX + "m", EX + "door1", {"model": "revolute"})


def test_handles_not_cleaned_since(smap: SemanticMap) -> None:
    _kitchen(smap)
    h1, h2 = EX + "d1/handle", EX + "c1/handle"
    clean = EpisodeRecord(
        EX + "clean/1",
        h1,
        "clean",
        "r1",
        T0,
        T0 + timedelta(minutes=2),
        "succeeded",
        note="3 passes",
    )
    failed = EpisodeRecord(
        EX + "clean/2", h2, "clean", "r1", T0, T0 + timedelta(minutes=2), "failed", "grasp_failed"
    )
    smap.add(clean, failed)
    assert smap.handles_not_cleaned_since(T0) == [h2]
    assert smap.handles_not_cleaned_since(T0 + timedelta(hours=1)) == [h2, h1]
    assert smap.get_episode(EX + "clean/1").note == "3 passes"
    with pytest.raises(InvalidInputError, match="timezone-aware"):
        smap.handles_not_cleaned_since(T0.replace(tzinfo=None))


def test_remove_cascades_and_keeps_the_map_valid(smap: SemanticMap) -> None:
    _kitchen(smap)
    smap.put(
        prismatic(EX + "d1", 1),
        prismatic(EX + "d1", 2).__class__(
            EX + "d1/model/2", EX + "d1", "rigid", RigidParameters(Pose((0, 0, 0))), None, "learned"
        ),
    )
    part = PartRecord(EX + "part", EX + "d1", "p.ply", CHECKSUM, 5, (0, 0, 0), (1, 1, 1))
    smap.add(part, DoorFeaturesRecord(EX + "d1", 0.2, 0.6, 0.7, 0.0, 0.05), episode(EX + "d1", 1))
    smap.add(episode(EX + "c1", 2))
    current = smap.current_model(EX + "d1")
    assert current is not None and current.iri == EX + "d1/model/2"  # the last one written
    assert len(smap.models_of(EX + "d1")) == 2
    smap.remove(EX + "d1", robot="r3")
    with pytest.raises(NotFoundError):
        smap.get_object(EX + "d1")
    res = smap.query(
        "SELECT ?s ?p ?o WHERE { ?s ?p ?o FILTER (STRSTARTS(STR(?s), '" + EX + "d1') "
        "|| STRSTARTS(STR(?o), '"
        + EX
        + "d1') || ?s = <"
        + EX
        + "part> || ?s = <"
        + EX
        + "episode/1>) }"
    )
    assert isinstance(res, dict) and res["results"]["bindings"] == []
    assert [e.iri for e in smap.episodes()] == [EX + "episode/2"]
    assert smap.nearest_object((1.0, 0.0, 0.7)) is not None
    assert smap.nearest_object((1.0, 0.0, 0.7)).object != EX + "d1"  # type: ignore[union-attr]
    smap.remove(EX + "c1/handle")
    assert smap.handles_of(EX + "c1") == []
    assert smap.validate() == []
    with pytest.raises(InvalidInputError, match="still holds objects"):
        smap.remove(KITCHEN)
    with pytest.raises(NotFoundError):
        smap.remove(EX + "nothing")


def test_concurrent_writes_in_one_process_are_serialised(smap: SemanticMap) -> None:
    import threading

    smap.add(door())
    errors: list[BaseException] = []

    def writer(k: int) -> None:
        try:
            for i in range(3):
                smap.put(episode(EX + "door1", 100 * k + i, minutes=i), robot=f"r{k}")
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert len(smap.episodes(EX + "door1")) == 9
    assert smap.validate() == []
