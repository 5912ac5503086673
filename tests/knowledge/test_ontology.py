"""The ontology parses, defines every ARTIMAP term, and fixes the IRIs other code relies on."""

from __future__ import annotations

import pytest
from rdflib import OWL, RDF, RDFS, Graph, URIRef

from knowledge.namespaces import ARTIMAP, KNOWROB
from ontologies import path_of

AM = "https://w3id.org/artimap#"


@pytest.fixture(scope="module")
def ontology() -> Graph:
    return Graph().parse(path_of("artimap.ttl"), format="turtle")


def test_every_artimap_term_is_defined_in_the_ontology(ontology: Graph) -> None:
    assert not [t for t in dir(ARTIMAP) if (URIRef(t), None, None) not in ontology]


def test_every_ontology_term_is_in_the_namespace(ontology: Graph) -> None:
    defined = {str(s) for s in ontology.subjects() if str(s).startswith(AM)}
    assert defined == {str(t) for t in dir(ARTIMAP)}


def test_unknown_term_raises() -> None:
    with pytest.raises(AttributeError):
        _ = ARTIMAP.Drawr


@pytest.mark.parametrize(
    "kind", ["Drawer", "CabinetDoor", "Refrigerator", "Dishwasher", "Oven", "RoomDoor"]
)
def test_object_kinds_are_articulated_objects(ontology: Graph, kind: str) -> None:
    assert (URIRef(AM + kind), RDFS.subClassOf, ARTIMAP.ArticulatedObject) in ontology


@pytest.mark.parametrize("kind", ["RigidModel", "PrismaticModel", "RevoluteModel"])
def test_model_kinds(ontology: Graph, kind: str) -> None:
    assert (URIRef(AM + kind), RDFS.subClassOf, ARTIMAP.ArticulationModel) in ontology


@pytest.mark.parametrize("kind", ["BarHandle", "KnobHandle", "LeverHandle"])
def test_handle_kinds(ontology: Graph, kind: str) -> None:
    assert (URIRef(AM + kind), RDFS.subClassOf, ARTIMAP.Handle) in ontology


def test_model_sources_and_failure_modes_are_closed_lists(ontology: Graph) -> None:
    for cls, members in [
        (ARTIMAP.ModelSource, {"Learned", "Prior", "Taught"}),
        (
            ARTIMAP.FailureMode,
            {
                "HandleNotFound",
                "GraspFailed",
                "SlippedAtStart",
                "SlippedDuringMotion",
                "TooHeavyAtStart",
                "TooHeavyDuringMotion",
                "Locked",
                "Blocked",
                "WorkspaceLimit",
                "IKFailure",
                "Timeout",
            },
        ),
    ]:
        head = ontology.value(cls, OWL.oneOf)
        listed = {str(m)[len(AM) :] for m in ontology.items(head)}
        assert members <= listed
        for m in listed:
            assert (URIRef(AM + m), RDF.type, cls) in ontology


def test_pose_components_are_doubles(ontology: Graph) -> None:
    for p in ["x", "y", "z", "qx", "qy", "qz", "qw"]:
        assert (URIRef(AM + p), RDFS.range, URIRef("http://www.w3.org/2001/XMLSchema#double")) in (
            ontology
        )


def test_aligned_with_knowrob(ontology: Graph) -> None:
    assert (ARTIMAP.Drawer, RDFS.subClassOf, KNOWROB.Drawer) in ontology
    assert (ARTIMAP.Kitchen, OWL.equivalentClass, KNOWROB.Kitchen) in ontology
    assert (ARTIMAP.Handle, RDFS.subClassOf, KNOWROB.Handle) in ontology
