"""Import (KnowRob 1 mapping, foreign RDF, artimap round trip) and export."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rdflib import Graph, URIRef
from rdflib.compare import isomorphic

from articulation.errors import InvalidInputError
from knowledge import ARTIMAP, PrismaticParameters, RevoluteParameters, SemanticMap
from tests.knowledge.conftest import EX, door, drawer, episode, handle, revolute, snapshot

IAS = "http://knowrob.org/kb/ias_semantic_map.owl#"
PROV = "http://www.w3.org/ns/prov#"


@pytest.fixture(scope="module")
def ias(shared_data: Path) -> SemanticMap:
    smap = SemanticMap.open("memory:")
    report = smap.import_file(shared_data / "knowrob_maps" / "ias_semantic_map.owl")
    assert report.knowrob and report.triples == 2600
    assert (report.objects, report.handles, report.models) == (21, 19, 14)
    return smap


def test_knowrob_objects_by_kind(ias: SemanticMap) -> None:
    assert len(ias.objects_by_kind("cabinet_door")) == 11  # 11 knowrob:Cupboard, all hinged
    assert len(ias.objects_by_kind("drawer")) == 8
    assert ias.objects_by_kind("oven") == [IAS + "oven0"]
    assert ias.objects_by_kind("dishwasher") == [IAS + "dishwasher0"]
    assert ias.objects_by_kind("refrigerator") == []
    kitchen = IAS + "F360-Containers-revised-walls"
    assert len(ias.objects_by_kind(kitchen=kitchen)) == 21
    cupboard = ias.get_object(IAS + "cupboard7")
    assert cupboard.size is not None
    assert np.allclose(cupboard.size, [0.52068, 0.737592, 0.5555321], atol=1e-6)  # xsd:float


def test_knowrob_handles_have_the_newest_perception_pose(ias: SemanticMap) -> None:
    assert ias.stats()["handles"] == 19
    h = ias.handle_of(IAS + "cupboard7")
    assert h.iri == IAS + "handle17011" and h.pose is not None
    # the translation column of the handle's newest SemanticMapPerception, from the originals
    res = ias.query(
        "PREFIX k: <http://knowrob.org/kb/knowrob.owl#> "
        "SELECT ?x ?y ?z WHERE { GRAPH ?g { ?p k:objectActedOn <" + IAS + "handle17011> ; "
        "k:eventOccursAt ?m . ?m k:m03 ?x ; k:m13 ?y ; k:m23 ?z } }"
    )
    assert isinstance(res, dict)
    [row] = res["results"]["bindings"]
    expected = [float(row[k]["value"]) for k in ("x", "y", "z")]
    assert np.allclose(h.pose.position, expected, atol=1e-6)
    # closet0's door1 has only a control knob: no handle
    assert ias.handles_of(IAS + "closet0") == []


def test_knowrob_hinges_become_prior_models_without_limits(ias: SemanticMap) -> None:
    stats = ias.stats()
    assert stats["models_by_kind"] == {"RevoluteModel": 14}
    assert stats["models_by_source"] == {"Prior": 14}
    models = [m for o in ias.objects_by_kind() for m in ias.models_of(o)]
    assert len(models) == 14
    # the 2010 map gives no joint limits and no axes
    assert all(m.range is None and m.parameters is None for m in models)
    closet = ias.models_of(IAS + "closet0")
    assert len(closet) == 2  # two doors
    current = ias.current_model(IAS + "closet0")
    assert current is not None and current.iri == IAS + "hinge_54/model"
    assert all(not ias.models_of(d) for d in ias.objects_by_kind("drawer"))


def test_knowrob_originals_stay_in_their_named_graph(ias: SemanticMap) -> None:
    res = ias.query(
        "SELECT ?g (COUNT(*) AS ?n) WHERE { GRAPH ?g { ?s ?p ?o } "
        "FILTER (STRSTARTS(STR(?g), 'https://w3id.org/artimap/graph/import/')) } GROUP BY ?g"
    )
    assert isinstance(res, dict)
    [row] = res["results"]["bindings"]
    assert int(row["n"]["value"]) == 2600
    # owl:imports is kept as data, never followed
    ask = ias.query(
        "ASK { GRAPH ?g { ?o <http://www.w3.org/2002/07/owl#imports> "
        "<package://knowrob_common/owl/knowrob.owl> } }"
    )
    assert ask == {"head": {}, "boolean": True}
    assert ias.validate() == []


SYNTHETIC = """
@prefix k: <http://knowrob.org/kb/knowrob.owl#> .
@prefix m: <http://example.org/map#> .
@prefix xsd: <http://www.w3.org/2001/XMLSchema#> .
m:map a k:SemanticEnvironmentMap .
m:cup a k:Cupboard ; k:describedInMap m:map ; k:properPhysicalParts m:door .
m:door a k:Door ; k:properPhysicalParts m:handle .
m:cup k:hingedTo m:door .
m:hinge a k:HingedJoint ; k:hingedTo m:door ; k:connectedTo-Rigidly m:cup ;
    k:direction m:up ; k:minJointValue "0.0"^^xsd:float ; k:maxJointValue "1.57"^^xsd:float .
m:up k:vectorX "0.0"^^xsd:float ; k:vectorY "0.0"^^xsd:float ; k:vectorZ "2.0"^^xsd:float .
m:handle a k:Handle .
m:fridge a k:Refrigerator ; k:describedInMap m:map .
m:drw a k:Drawer ; k:describedInMap m:map ; k:properPhysicalParts m:front .
m:front a k:Door .
m:slide a k:PrismaticJoint ; k:prismaticallyConnectedTo m:front ; k:connectedTo-Rigidly m:drw ;
    k:direction m:out ; k:minJointValue 0.0 ; k:maxJointValue 0.4 .
m:out k:vectorX -1.0 ; k:vectorY 0.0 ; k:vectorZ 0.0 .
m:p1 a k:SemanticMapPerception ; k:objectActedOn m:hinge ; k:eventOccursAt m:r1 ;
    k:startTime m:timepoint_10.0 .
m:p2 a k:SemanticMapPerception ; k:objectActedOn m:handle ; k:eventOccursAt m:r2 ;
    k:startTime m:timepoint_10.0 .
m:p3 a k:SemanticMapPerception ; k:objectActedOn m:handle ; k:eventOccursAt m:r3 ;
    k:startTime m:timepoint_20.0 .
"""


def _matrix(name: str, x: float, y: float, z: float) -> str:
    vals = {f"m{i}{j}": float(i == j) for i in range(4) for j in range(4)}
    vals.update({"m03": x, "m13": y, "m23": z})
    body = " ; ".join(f"k:{k} {v!r}" for k, v in vals.items())
    return f"m:{name} {body} .\n"


def test_knowrob_mapping_of_limits_axes_and_reversed_hinges(tmp_path: Path) -> None:
    path = tmp_path / "synthetic.ttl"
    text = SYNTHETIC + _matrix("r1", 1.0, 0.0, 1.0) + _matrix("r2", 1.5, 0.3, 1.0)
    path.write_text(text + _matrix("r3", 1.6, 0.4, 1.0), encoding="utf-8")
    with SemanticMap.open("memory:") as smap:
        report = smap.import_file(path)
        assert (report.objects, report.handles, report.models) == (3, 1, 2)
        assert smap.get_object("http://example.org/map#cup").kind == "cabinet_door"
        assert smap.get_object("http://example.org/map#fridge").pose is None  # loose profile
        h = smap.handle_of("http://example.org/map#cup")
        assert h.pose is not None and np.allclose(h.pose.position, [1.6, 0.4, 1.0])  # newest
        hinge = smap.current_model("http://example.org/map#cup")
        assert hinge is not None and hinge.kind == "revolute" and hinge.source == "prior"
        assert hinge.range == pytest.approx((0.0, 1.57))
        assert isinstance(hinge.parameters, RevoluteParameters)
        assert np.allclose(hinge.parameters.axis_direction, [0, 0, 1])
        assert hinge.parameters.radius == pytest.approx(np.hypot(0.6, 0.4))
        slide = smap.current_model("http://example.org/map#drw")
        assert slide is not None and slide.kind == "prismatic" and slide.range == (0.0, 0.4)
        assert slide.parameters is None  # no pose for its origin in this map
        assert smap.validate() == []


def test_foreign_rdf_goes_to_its_own_graph(tmp_path: Path) -> None:
    path = tmp_path / "plain.nt"
    path.write_text(
        '<http://e/a> <http://e/b> "c" .\n_:x <http://e/b> <http://e/a> .\n', encoding="utf-8"
    )
    with SemanticMap.open("memory:") as smap:
        report = smap.import_file(path)
        assert report.graph is not None and not report.knowrob and report.triples == 2
        res = smap.query("SELECT ?s WHERE { GRAPH ?g { ?s <http://e/b> <http://e/a> } }")
        assert isinstance(res, dict)
        [row] = res["results"]["bindings"]
        assert row["s"]["type"] == "uri"  # skolemized
        assert smap.query("ASK { <http://e/a> ?p ?o }") == {"head": {}, "boolean": False}


def test_unparsable_file_changes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "bad.owl"
    path.write_text(
        "<rdf:RDF xmlns:rdf='http://www.w3.org/1999/02/22-rdf-syntax-ns#'><oops", encoding="utf-8"
    )
    with SemanticMap.open("memory:") as smap:
        before = snapshot(smap)
        with pytest.raises(InvalidInputError, match=r"cannot parse bad\.owl"):
            smap.import_file(path)
        with pytest.raises(InvalidInputError, match="format"):
            smap.import_file(path, format="json-ld")
        assert snapshot(smap) == before


def _without_provenance(g: Graph) -> Graph:
    writes = set(g.subjects(URIRef(str(ARTIMAP) + "wasNothing"), None))
    out = Graph()
    for s, p, o in g:
        if (
            str(p).startswith(PROV)
            or s in writes
            or "/data/write/" in str(s)
            or "/data/agent/" in str(s)
        ):
            continue
        out.add((s, p, o))
    return out


def test_export_import_round_trip(tmp_path: Path) -> None:
    out = tmp_path / "map.ttl"
    with SemanticMap.open("memory:") as a:
        a.add(drawer(), door(), handle(EX + "door1"), revolute(EX + "door1"))
        a.add(episode(EX + "door1", 1, "failed", "blocked"), robot="r1")
        n = a.export(out)
        assert n > 50
        original = a.query("CONSTRUCT { ?s ?p ?o } WHERE { ?s ?p ?o }")
    with SemanticMap.open("memory:") as b:
        report = b.import_file(out)
        assert report.graph is None  # an artimap map is merged, not set aside
        again = b.query("CONSTRUCT { ?s ?p ?o } WHERE { ?s ?p ?o }")
        assert isinstance(original, Graph) and isinstance(again, Graph)
        assert isomorphic(_without_provenance(original), _without_provenance(again))
        model = b.current_model(EX + "door1")
        assert model is not None and isinstance(model.parameters, RevoluteParameters)
        assert not isinstance(model.parameters, PrismaticParameters)
        assert b.validate() == []
