"""Public change subscription and limited (streamed) queries of ``SemanticMap``."""

from __future__ import annotations

import threading

import pytest

from articulation.errors import InvalidInputError, ShapeViolationError
from knowledge import QueryLimitError, QueryResult, SemanticMap
from tests.knowledge.conftest import EX, KITCHEN, drawer, episode, handle, prismatic

MANY = "SELECT ?s ?p ?o WHERE { ?s ?p ?o }"


def test_subscribers_get_the_changed_subjects_after_each_commit(smap: SemanticMap) -> None:
    seen: list[frozenset[str]] = []
    committed: list[bool] = []

    def listener(changed: frozenset[str]) -> None:
        # called after the commit: the write is already visible
        committed.append(smap.get_object(EX + "drawer1").iri == EX + "drawer1")
        seen.append(changed)

    unsubscribe = smap.subscribe(listener)
    smap.add(drawer(), handle(EX + "drawer1"), robot="r1")
    assert committed == [True]
    assert {EX + "drawer1", EX + "drawer1/handle", KITCHEN} <= seen[0]
    assert all(isinstance(i, str) for i in seen[0])
    smap.put(prismatic(EX + "drawer1"), episode(EX + "drawer1", 1), robot="r1")
    assert {EX + "drawer1/model/1", EX + "episode/1"} <= seen[1]
    # a rejected write commits nothing and notifies nobody
    with pytest.raises(ShapeViolationError):
        smap.sparql_update(f"INSERT DATA {{ <{EX}drawer1> <https://w3id.org/artimap#hasPose> 3 }}")
    assert len(seen) == 2
    smap.remove(EX + "episode/1")
    assert EX + "episode/1" in seen[2]
    unsubscribe()
    unsubscribe()  # harmless
    smap.remove(EX + "drawer1/model/1")
    assert len(seen) == 3


def test_a_failing_listener_never_fails_the_write(smap: SemanticMap) -> None:
    calls: list[int] = []

    def broken(_changed: frozenset[str]) -> None:
        raise RuntimeError("listener bug")

    smap.subscribe(broken)
    smap.subscribe(lambda c: calls.append(len(c)))
    smap.add(drawer())
    assert calls and smap.get_object(EX + "drawer1")
    with pytest.raises(InvalidInputError):
        smap.subscribe(42)  # type: ignore[arg-type]


def _fill(smap: SemanticMap, n: int) -> None:
    smap.add(*(drawer(f"d{i}", x=float(i)) for i in range(n)))


def test_limited_query_streams_and_stops_at_the_row_limit(smap: SemanticMap) -> None:
    _fill(smap, 50)
    res = smap.query_limited(
        "SELECT ?o WHERE { ?o a <https://w3id.org/artimap#Drawer> }", max_rows=50
    )
    assert isinstance(res, QueryResult) and res.form == "select" and res.size == 50
    assert res.as_json()["head"]["vars"] == ["o"]
    assert res.rows[0]["o"]["type"] == "uri"
    with pytest.raises(QueryLimitError) as err:
        smap.query_limited(MANY, max_rows=10)
    assert err.value.reason == "too_many_results" and err.value.limit == 10
    ask = smap.query_limited("ASK { ?s a <https://w3id.org/artimap#Drawer> }", max_rows=0)
    assert ask.form == "ask" and ask.boolean is True
    graph = smap.query_limited(
        f"CONSTRUCT {{ ?s ?p ?o }} WHERE {{ BIND(<{EX}d1> AS ?s) ?s ?p ?o }}", max_rows=100
    )
    assert graph.form == "graph" and graph.size > 3
    with pytest.raises(QueryLimitError):
        smap.query_limited("CONSTRUCT { ?s ?p ?o } WHERE { ?s ?p ?o }", max_rows=5)


def test_limited_query_stops_at_the_deadline_and_on_cancel(smap: SemanticMap) -> None:
    _fill(smap, 40)
    # a cross product of every triple with itself: far more solutions than can be read
    heavy = "SELECT * WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i }"
    with pytest.raises(QueryLimitError) as err:
        smap.query_limited(heavy, timeout_s=0.2)
    assert err.value.reason == "timeout" and err.value.limit == 0.2
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(QueryLimitError) as err:
        smap.query_limited(heavy, cancel=cancel)
    assert err.value.reason == "cancelled"


def test_limited_query_refuses_bad_input_clearly(smap: SemanticMap) -> None:
    with pytest.raises(InvalidInputError, match="malformed SPARQL query"):
        smap.query_limited("SELEKT nothing")
    with pytest.raises(InvalidInputError, match="malformed SPARQL query"):
        smap.query_limited("INSERT DATA { <a:b> <a:c> <a:d> }")
    with pytest.raises(InvalidInputError, match="timeout_s"):
        smap.query_limited(MANY, timeout_s=0)
    with pytest.raises(InvalidInputError, match="max_rows"):
        smap.query_limited(MANY, max_rows=-1)


def test_limited_query_from_another_thread(smap: SemanticMap) -> None:
    """Result iterators are dropped where they were made, even when a limit stops them."""
    _fill(smap, 30)
    errors: list[BaseException] = []

    def run() -> None:
        try:
            smap.query_limited(MANY, max_rows=5)
        except QueryLimitError as exc:
            errors.append(exc)

    threads = [threading.Thread(target=run) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert len(errors) == 4


def test_limited_query_calls_pause_between_slices_of_solutions(smap: SemanticMap) -> None:
    from knowledge._results import PAUSE_EVERY

    _fill(smap, 50)
    calls: list[int] = []
    res = smap.query_limited(
        "SELECT ?o WHERE { ?o a <https://w3id.org/artimap#Drawer> }",
        max_rows=100,
        pause=lambda: calls.append(1),
    )
    assert res.size == 50
    # before solution 0, 16, 32, 48 (one slice of PAUSE_EVERY solutions each)
    assert PAUSE_EVERY == 16 and len(calls) == 4
    graph_calls: list[int] = []
    smap.query_limited(
        "CONSTRUCT { ?o a <https://w3id.org/artimap#Drawer> } "
        "WHERE { ?o a <https://w3id.org/artimap#Drawer> }",
        max_rows=100,
        pause=lambda: graph_calls.append(1),
    )
    assert len(graph_calls) == 4
