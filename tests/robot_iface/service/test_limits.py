"""A heavy query neither blocks other queries nor a robot's control loop."""

from __future__ import annotations

import threading
import time

import pyoxigraph as ox
import pytest

from knowledge import SemanticMap
from robot_iface.service import Limits, ServiceError, SparqlEngine

HEAVY_AGGREGATE = (
    "SELECT (COUNT(*) AS ?n) WHERE { ?a <urn:p> ?b . ?c <urn:p> ?d . FILTER(?b != ?d) }"
)


@pytest.fixture
def engine() -> SparqlEngine:
    smap = SemanticMap.open("memory:")
    data = "".join(f'<urn:x:{i}> <urn:p> "{i}" .\n' for i in range(2000)).encode()
    smap._backend.load_default(data, ox.RdfFormat.N_TRIPLES)  # type: ignore[attr-defined]
    eng = SparqlEngine(smap, limits=Limits(query_timeout_s=0.3, max_concurrent_queries=2))
    yield eng
    eng.close()


def test_heavy_aggregate_times_out_while_a_control_loop_and_small_queries_run(
    engine: SparqlEngine,
) -> None:
    gaps: list[float] = []
    stop = threading.Event()

    def control_loop() -> None:  # a 100 Hz loop, as the opening controller runs
        last = time.perf_counter()
        while not stop.is_set():
            time.sleep(0.01)
            now = time.perf_counter()
            gaps.append(now - last)
            last = now

    loop = threading.Thread(target=control_loop)
    loop.start()
    try:
        t0 = time.perf_counter()
        with pytest.raises(ServiceError) as err:
            engine.run(HEAVY_AGGREGATE)
        waited = time.perf_counter() - t0
        assert err.value.code == "timeout"
        assert waited < 1.0  # answered at the limit, not when the evaluation ends
        # the other slot still answers small queries at once
        t0 = time.perf_counter()
        assert engine.run("ASK { <urn:x:7> <urn:p> ?o }").boolean is True
        assert time.perf_counter() - t0 < 0.5
    finally:
        stop.set()
        loop.join()
    # A query that held the GIL would stall the loop for the whole evaluation (over 1 s);
    # 0.25 s leaves room for a loaded CI machine's scheduling jitter.
    assert max(gaps) < 0.25, f"the control loop stalled for {max(gaps) * 1e3:.0f} ms"


def test_busy_when_every_slot_is_taken(engine: SparqlEngine) -> None:
    results: list[str] = []

    def heavy() -> None:
        try:
            engine.run(HEAVY_AGGREGATE)
        except ServiceError as exc:
            results.append(exc.code)

    threads = [threading.Thread(target=heavy) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == ["timeout", "timeout"]
    # both evaluations still hold their slots (Oxigraph cannot stop an aggregate): a new
    # query waits up to the time limit for a slot, then is told the service is busy
    t0 = time.perf_counter()
    with pytest.raises(ServiceError) as err:
        engine.run("ASK { <urn:x:1> ?p ?o }")
    assert err.value.code == "busy" and err.value.status == 503
    assert time.perf_counter() - t0 < 1.0
