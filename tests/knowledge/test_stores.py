"""Stores: URL forms, the embedded store's persistence and lock, a real remote SPARQL server."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from rdflib import URIRef

from articulation.errors import InvalidInputError, NotFoundError, ShapeViolationError, StoreError
from knowledge import SemanticMap
from knowledge._store import RemoteBackend, _remote_urls, open_backend
from tests.knowledge.conftest import EX, KITCHEN, T0, door, drawer, episode, handle, revolute

OXIGRAPH = Path(sys.executable).parent / "oxigraph"


def test_store_url_forms() -> None:
    assert _remote_urls("sparql+http://127.0.0.1:7878/query") == (
        "http://127.0.0.1:7878/query",
        "http://127.0.0.1:7878/update",
    )
    assert _remote_urls("sparql+https://h/ds/sparql") == (
        "https://h/ds/sparql",
        "https://h/ds/update",
    )
    assert _remote_urls("sparql+http://h:1/q?update=/u") == ("http://h:1/q", "http://h:1/u")
    assert _remote_urls("sparql+http://h/x?update=http://other/up") == (
        "http://h/x",
        "http://other/up",
    )
    for bad in ("ftp://host/x", "sparql+ftp://h/q", "redis:6379"):
        with pytest.raises(InvalidInputError):
            open_backend(bad)


def test_missing_map_is_not_created(tmp_path: Path) -> None:
    with pytest.raises(NotFoundError, match="no map"):
        SemanticMap.open(str(tmp_path / "absent"), create=False)
    assert not (tmp_path / "absent").exists()


def test_embedded_store_persists_across_reopen(tmp_path: Path) -> None:
    path = str(tmp_path / "map")
    with SemanticMap.open(path) as smap:
        smap.add(door(), handle(EX + "door1"), revolute(EX + "door1"))
    with SemanticMap.open(path, create=False) as smap:
        assert smap.oxigraph_store is not None
        assert smap.objects_by_kind("cabinet_door") == [EX + "door1"]
        model = smap.current_model(EX + "door1")
        assert model is not None and model.range == (0.0, 1.6)
        assert smap.nearest_object((2.0, 0.5, 1.2)) is not None
    with SemanticMap.open(path, read_only=True) as smap:
        assert smap.handle_of(EX + "door1").kind == "bar"
        with pytest.raises(StoreError, match="write to the map store failed"):
            smap.put(drawer())


def test_embedded_store_is_locked_while_open(tmp_path: Path) -> None:
    path = str(tmp_path / "map")
    with SemanticMap.open(path):
        code = (
            "import sys\n"
            "from knowledge import SemanticMap\n"
            "from articulation.errors import StoreError\n"
            "try:\n"
            f"    SemanticMap.open({path!r})\n"
            "except StoreError as exc:\n"
            "    print(exc); sys.exit(3)\n"
        )
        result = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=60
        )
        assert result.returncode == 3, result.stderr
        assert "locked by another process" in result.stdout


def test_locked_in_process_is_a_store_error(tmp_path: Path) -> None:
    path = str(tmp_path / "map")
    with SemanticMap.open(path), pytest.raises(StoreError, match="locked"):
        SemanticMap.open(path)


# remote ---------------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    port = _free_port()
    location = tmp_path_factory.mktemp("oxigraph-server")
    proc = subprocess.Popen(
        [str(OXIGRAPH), "serve", "--location", str(location), "--bind", f"127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    url = f"http://127.0.0.1:{port}/query"
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                urllib.request.urlopen(url + "?query=ASK%7B%7D", timeout=1).read()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("oxigraph serve did not start") from None
                time.sleep(0.1)
        yield f"sparql+{url}"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def remote(server: str) -> Iterator[SemanticMap]:
    with SemanticMap.open(server) as smap:
        smap._backend.update("DROP ALL")  # type: ignore[attr-defined]
        smap.init()
        yield smap


def _remote_quads(smap: SemanticMap) -> set[tuple[object, ...]]:
    return set(smap._backend.quads())  # type: ignore[attr-defined]


@pytest.mark.net
def test_remote_map_round_trip_and_named_queries(remote: SemanticMap) -> None:
    assert isinstance(remote._backend, RemoteBackend)  # type: ignore[attr-defined]
    assert remote.oxigraph_store is None
    remote.add(drawer("d1", 1.0, 0.0), drawer("d2", 1.0, 1.0), door())
    remote.add(handle(EX + "door1", "knob"), revolute(EX + "door1"))
    remote.add(episode(EX + "d1", 1, "failed", "grasp_failed"))
    got = remote.nearest_object((1.1, 0.9, 0.7))
    assert got is not None and got.object == EX + "d2"
    assert remote.handle_of(EX + "door1").kind == "knob"
    model = remote.current_model(EX + "door1")
    assert model is not None and model.kind == "revolute"
    assert remote.objects_never_opened(kitchen=KITCHEN) == [EX + "d1", EX + "d2", EX + "door1"]
    assert [f.failure_mode for f in remote.objects_last_failed()] == ["grasp_failed"]
    assert remote.objects_by_kind("drawer", kitchen=KITCHEN) == [EX + "d1", EX + "d2"]
    assert [f.object for f in remote.objects_last_failed(kitchen=KITCHEN)] == [EX + "d1"]
    assert remote.handles_not_cleaned_since(T0) == [EX + "door1/handle"]
    assert remote.validate() == []
    res = remote.query("SELECT ?o ?k WHERE { ?o a ?k }", {"o": URIRef(EX + "d1")})
    assert isinstance(res, dict) and len(res["results"]["bindings"]) >= 2


@pytest.mark.net
def test_remote_rejected_write_leaves_server_unchanged(remote: SemanticMap) -> None:
    remote.add(door())
    before = _remote_quads(remote)
    with pytest.raises(ShapeViolationError, match="RevoluteCommonShape"):
        remote.put(revolute(EX + "door1", radius=-1.0))
    with pytest.raises(InvalidInputError):
        remote.query("SELECT WHERE {")
    assert _remote_quads(remote) == before


@pytest.mark.net
def test_remote_blank_nodes_are_skolemized(remote: SemanticMap) -> None:
    remote.sparql_update(
        'INSERT DATA { <https://example.org/s> <https://example.org/p> [ <https://example.org/q> "v" ] }'
    )
    rows = remote.query("SELECT ?o WHERE { <https://example.org/s> <https://example.org/p> ?o }")
    assert isinstance(rows, dict)
    [row] = rows["results"]["bindings"]
    assert row["o"]["type"] == "uri" and "/.well-known/genid/" in row["o"]["value"]


def test_unreachable_remote_is_a_store_error() -> None:
    port = _free_port()
    with pytest.raises(StoreError, match="cannot reach"):
        SemanticMap.open(f"sparql+http://127.0.0.1:{port}/query")


@pytest.mark.net
def test_cli_on_the_remote_store(server: str, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from robot_iface.cli import main

    with SemanticMap.open(server) as smap:
        smap._backend.update("DROP ALL")  # type: ignore[attr-defined]
    assert main(["map", "init", "--map", server]) == 0
    with SemanticMap.open(server, create=False) as smap:
        smap.add(drawer())
    capsys.readouterr()
    q = "SELECT ?o WHERE { ?o a <https://w3id.org/artimap#Drawer> }"
    assert main(["query", q, "--map", server]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [b["o"]["value"] for b in data["results"]["bindings"]] == [EX + "drawer1"]
    assert main(["query", "SELECT ?o WHERE {", "--map", server]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.net
def test_remote_limited_query_and_change_subscription(remote: SemanticMap) -> None:
    from knowledge import QueryLimitError

    seen: list[frozenset[str]] = []
    remote.subscribe(seen.append)
    remote.add(drawer("d1", 1.0, 0.0), drawer("d2", 1.0, 1.0))
    assert seen and EX + "d1" in seen[0]
    res = remote.query_limited(
        "SELECT ?o WHERE { ?o a <https://w3id.org/artimap#Drawer> }", timeout_s=10, max_rows=2
    )
    assert res.form == "select" and {r["o"]["value"] for r in res.rows} == {EX + "d1", EX + "d2"}
    with pytest.raises(QueryLimitError) as err:
        remote.query_limited("SELECT * WHERE { ?s ?p ?o }", max_rows=3)
    assert err.value.reason == "too_many_results"
    graph = remote.query_limited(f"DESCRIBE <{EX}d1>", max_rows=1000)
    assert graph.form == "graph" and graph.size > 3


def _learner(url: str, robot: str, n_poses: int, start: str, barrier: Any, n: int) -> None:
    """One robot process: learns every object of the kitchen, racing the other one."""
    from datetime import datetime

    from tests.knowledge.test_concurrent_writers import explore_episode, learned

    with SemanticMap.open(url) as smap:
        barrier.wait(60)
        for i in range(n):
            model = learned(f"{EX}c{i}", robot, n_poses)
            smap.put(model, explore_episode(model, robot, datetime.fromisoformat(start)))


@pytest.mark.net
def test_two_processes_learning_the_same_objects_on_a_shared_store(
    remote: SemanticMap, server: str
) -> None:
    import multiprocessing as mp
    from datetime import UTC, datetime

    n = 12
    remote.add(*(drawer(f"c{i}", float(i), 0.0) for i in range(n)))
    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(2)
    start = datetime.now(UTC).isoformat()
    procs = [
        ctx.Process(target=_learner, args=(server, "r1", 200, start, barrier, n)),
        ctx.Process(target=_learner, args=(server, "r2", 60, start, barrier, n)),
    ]
    for p in procs:
        p.start()
    for p in procs:
        p.join(180)
        assert p.exitcode == 0
    for i in range(n):
        obj = f"{EX}c{i}"
        links = remote.query(
            "SELECT ?m WHERE { ?o <https://w3id.org/artimap#hasModel> ?m }",
            {"o": URIRef(obj)},
        )
        assert isinstance(links, dict)
        assert [b["m"]["value"] for b in links["results"]["bindings"]] == [f"{obj}/model/r1"]
        assert {e.robot for e in remote.episodes(obj)} == {"r1", "r2"}  # no write lost
        assert len(remote.models_of(obj)) == 2
    assert remote.validate() == []
