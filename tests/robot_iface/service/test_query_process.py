"""Queries answered in a separate process from a replica of the map (``QueryProcess``):
the same answers and errors as in-process, every write seen by the next query."""

from __future__ import annotations

import json
from collections.abc import Iterator

import pytest

from knowledge import SemanticMap
from robot_iface.service import ServiceError, SparqlEngine
from robot_iface.service._config import Limits
from robot_iface.service._query_process import QueryProcess
from tests.robot_iface.service.helpers import fill_map, object_iri

LIMITS = Limits(query_timeout_s=2.0, max_results=50, max_concurrent_queries=2)
COUNT = "SELECT (COUNT(?o) AS ?n) WHERE { ?o a <https://w3id.org/artimap#Drawer> }"
JSON = "application/sparql-results+json"


@pytest.fixture(scope="module")
def served() -> Iterator[tuple[SemanticMap, SparqlEngine, SparqlEngine]]:
    smap = SemanticMap.open("memory:")
    smap.init()
    fill_map(smap, 10)
    process = QueryProcess(smap, LIMITS)
    remote = SparqlEngine(smap, limits=LIMITS, query_process=process)
    local = SparqlEngine(smap, limits=LIMITS)
    try:
        yield smap, remote, local
    finally:
        local.close()
        remote.close()
        process.close()
        assert not process.alive
        smap.close()


def _count(engine: SparqlEngine) -> int:
    body = engine.query(COUNT, accept=JSON).body
    return int(json.loads(body)["results"]["bindings"][0]["n"]["value"])


@pytest.mark.parametrize(
    ("query", "accept"),
    [
        (COUNT, JSON),
        ("SELECT ?o ?l WHERE { ?o <https://w3id.org/artimap#label> ?l } ORDER BY ?o", "text/csv"),
        ("ASK { ?s ?p ?o }", "application/sparql-results+xml"),
        (f"DESCRIBE <{object_iri(3)}>", "application/n-triples"),
    ],
)
def test_the_same_answer_as_in_process(served: tuple, query: str, accept: str) -> None:
    _, remote, local = served
    a, b = remote.query(query, accept=accept), local.query(query, accept=accept)
    assert a.content_type == b.content_type
    if accept == "application/n-triples":
        assert sorted(a.body.splitlines()) == sorted(b.body.splitlines())
    else:
        assert a.body == b.body


@pytest.mark.parametrize(
    ("query", "accept", "code"),
    [
        ("SELECT WHERE", JSON, "malformed_query"),
        ("INSERT DATA { <urn:a> <urn:b> <urn:c> }", JSON, "update_not_allowed"),
        ("SELECT * WHERE { ?a ?b ?c . ?d ?e ?f }", JSON, "too_many_results"),
        (COUNT, "image/png", "not_acceptable"),
    ],
)
def test_the_same_errors_as_in_process(served: tuple, query: str, accept: str, code: str) -> None:
    _, remote, local = served
    for engine in (remote, local):
        with pytest.raises(ServiceError) as err:
            engine.query(query, accept=accept)
        assert err.value.code == code, err.value.as_json()


def test_a_write_is_seen_by_the_next_query(served: tuple) -> None:
    smap, remote, _ = served
    n = _count(remote)
    for k in range(5):
        fill_map_one(smap, 100 + k)
        assert _count(remote) == n + k + 1  # no wait: read your writes
    smap.remove(object_iri(100))
    assert _count(remote) == n + 4
    smap.sparql_update(
        f"DELETE {{ <{object_iri(101)}> <https://w3id.org/artimap#label> ?l }} "
        f'INSERT {{ <{object_iri(101)}> <https://w3id.org/artimap#label> "renamed" }} '
        f"WHERE {{ <{object_iri(101)}> <https://w3id.org/artimap#label> ?l }}"
    )
    q = f"SELECT ?l WHERE {{ <{object_iri(101)}> <https://w3id.org/artimap#label> ?l }}"
    assert remote.query(q, accept=JSON).body == served[2].query(q, accept=JSON).body
    assert b"renamed" in remote.query(q, accept=JSON).body


def fill_map_one(smap: SemanticMap, i: int) -> None:
    import numpy as np

    from articulation import Pose
    from knowledge import ArticulatedObjectRecord, HandleRecord
    from tests.robot_iface.service.helpers import KITCHEN

    pose = Pose(np.array([0.5 * i, 1.0, 0.8]), np.array([0.0, 0.0, 0.0, 1.0]))
    smap.add(
        ArticulatedObjectRecord(
            object_iri(i), "drawer", KITCHEN, pose, np.array([0.5, 0.2, 0.5]), label=f"d{i}"
        ),
        HandleRecord(object_iri(i) + "/handle", object_iri(i), "bar", pose),
    )


def test_a_bad_replica_is_refused() -> None:
    from articulation.errors import InvalidInputError

    smap = SemanticMap.open("memory:")
    with pytest.raises(InvalidInputError):
        smap.replicate(42)  # type: ignore[arg-type]
    smap.close()


def test_if_the_query_process_dies_queries_are_answered_in_process() -> None:
    smap = SemanticMap.open("memory:")
    smap.init()
    fill_map(smap, 3)
    process = QueryProcess(smap, LIMITS)
    engine = SparqlEngine(smap, limits=LIMITS, query_process=process)
    try:
        assert _count(engine) == 3
        process._proc.kill()
        process._proc.join(10)
        assert not process.alive
        fill_map_one(smap, 7)  # the replica is gone: the write still commits
        assert _count(engine) == 4  # answered in-process
    finally:
        engine.close()
        process.close()
        smap.close()
