"""Fault: the remote SPARQL server goes down and comes back. Writes are queued durably in
the journal (``knowledge._journal``) and replayed once, in order; reads keep working from
the last snapshot plus the queued writes; nothing is lost or applied twice."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest

from articulation.errors import StoreError
from knowledge import SemanticMap
from knowledge._journal import UpdateJournal
from knowledge._store import JOURNAL_GRAPH, JournaledBackend, RemoteBackend
from tests.fleet.helpers import OxigraphServer, Proc
from tests.fleet.test_sigkill import EP, episode, episode_triples
from tests.robot_iface.service.helpers import fill_map, object_iri

pytestmark = pytest.mark.net

COUNTER = "https://w3id.org/artimap/data/test/counter"
VALUE = "https://w3id.org/artimap/data/test/value"
INCREMENT = (
    f"DELETE {{ <{COUNTER}> <{VALUE}> ?x }} INSERT {{ <{COUNTER}> <{VALUE}> ?y }} "
    f"WHERE {{ <{COUNTER}> <{VALUE}> ?x BIND(?x + 1 AS ?y) }}"
)


def counter(backend: RemoteBackend | JournaledBackend) -> int:
    rows = backend.select(f"SELECT ?v WHERE {{ <{COUNTER}> <{VALUE}> ?v }}").rows
    assert len(rows) == 1, rows
    return int(rows[0]["v"]["value"])


def plain(server: OxigraphServer) -> RemoteBackend:
    return RemoteBackend(
        f"http://127.0.0.1:{server.port}/query", f"http://127.0.0.1:{server.port}/update"
    )


# the journal alone ---------------------------------------------------------------------------
def test_journal_survives_reopen_torn_tail_and_refuses_damage(tmp_path: Path) -> None:
    j = UpdateJournal(tmp_path / "j")
    a = j.append("INSERT DATA { <urn:a> <urn:p> 1 }")
    b = j.append("INSERT DATA { <urn:b> <urn:p> 2 }")
    j.append("INSERT DATA { <urn:c> <urn:p> 3 }")
    j.mark_done(a.seq)
    j.mark_rejected(b.seq, "no")
    with pytest.raises(StoreError, match="in use"):
        UpdateJournal(tmp_path / "j")
    j.close()
    # a crash while a line was written: the torn line was never acknowledged
    log = tmp_path / "j" / "journal.log"
    with open(log, "ab") as f:
        f.write(b'{"op": "update", "seq": 4, "id": "x", "upd')
    j = UpdateJournal(tmp_path / "j")
    assert [e.update for e in j.pending()] == ["INSERT DATA { <urn:c> <urn:p> 3 }"]
    assert [m for _, m in j.rejected()] == ["no"]
    d = j.append("INSERT DATA { <urn:d> <urn:p> 4 }")
    assert d.seq == 4
    j.compact()
    assert [e.seq for e in j.pending()] == [3, 4]
    j.close()
    j = UpdateJournal(tmp_path / "j")
    assert [e.seq for e in j.pending()] == [3, 4] and len(j.rejected()) == 1
    j.close()
    # damage before the last line is not a torn write: refuse to guess
    lines = log.read_bytes().split(b"\n")
    lines[0] = lines[0].replace(b"urn:b", b"urn:B")
    log.write_bytes(b"\n".join(lines))
    with pytest.raises(StoreError, match="damaged at line 1"):
        UpdateJournal(tmp_path / "j")


# a map on a server that goes away ------------------------------------------------------------
OFFLINE_WRITER = """
import sys
sys.path.insert(0, sys.argv[3])
from knowledge import SemanticMap
from tests.fleet.test_sigkill import episode
with SemanticMap.open(sys.argv[1], create=False, agent="r1") as smap:
    print('{"ready": true}', flush=True)
    for i in range(int(sys.argv[2]), int(sys.argv[2]) + 10):
        smap.put(episode(i), robot="r1")
        print(i, flush=True)
    # read its own queued writes and the map it read before
    assert len(smap.episodes(object_iri := smap.list_objects()[0].iri)) >= 1, object_iri
    print("read", len(smap.episodes()), flush=True)
    sys.stdout.flush()
    import os, signal
    os.kill(os.getpid(), signal.SIGKILL)  # a crash with writes queued
"""


def test_server_down_writes_queued_replayed_once_in_order(tmp_path: Path) -> None:
    server = OxigraphServer(tmp_path / "ox")
    journal = tmp_path / "journal"
    store = f"{server.store}?journal={journal}"
    try:
        with SemanticMap.open(store, agent="r1") as smap:
            fill_map(smap, 3)
            for i in range(5):
                smap.put(episode(i), robot="r1")
        server.stop()
        # the server is down: a robot process keeps working, then crashes
        child = Proc(
            [sys.executable, "-c", textwrap.dedent(OFFLINE_WRITER), store, "5", str(Path.cwd())],
            timeout_s=60,
        )
        acked = []
        while True:
            line = child.readline(60)
            assert line, child.stderr_text()
            if line.startswith("read"):
                assert int(line.split()[1]) == 15  # 5 from the snapshot, 10 queued
                break
            acked.append(int(line))
        child.proc.wait(timeout=30)
        assert acked == list(range(5, 15))
        j = UpdateJournal(journal)
        assert [e.seq for e in j.pending()] == list(range(j.last_seq - 9, j.last_seq + 1))
        j.close()
        server.start()
        with SemanticMap.open(store, agent="r1") as smap:  # replays at open
            assert len(smap.episodes()) == 15
        ox = plain(server)
        eps = ox.select(
            "SELECT ?e (COUNT(*) AS ?n) WHERE { ?e a <https://w3id.org/artimap#Episode> ; ?p ?o }"
            " GROUP BY ?e"
        ).rows
        got = {int(r["e"]["value"].rsplit("-", 1)[1]): int(r["n"]["value"]) for r in eps}
        assert got == {i: episode_triples(i) for i in range(15)}
        # the markers are gone once settled, and the journal is empty
        assert not ox.ask(f"ASK {{ GRAPH <{JOURNAL_GRAPH}> {{ ?s ?p ?o }} }}")
        j = UpdateJournal(journal)
        assert j.pending() == []
        j.close()
        with SemanticMap.open(server.store, create=False) as smap:
            assert smap.validate() == []
            assert smap.get_episode(EP.format(14)).object == object_iri(14 % 3)
    finally:
        server.stop()


class Crash(Exception):
    """Stands for the process dying between sending an entry and recording it."""


def test_replay_after_a_crash_between_send_and_done_applies_nothing_twice(
    tmp_path: Path,
) -> None:
    server = OxigraphServer(tmp_path / "ox")
    journal = tmp_path / "journal"
    try:
        plain(server).update(f"INSERT DATA {{ <{COUNTER}> <{VALUE}> 100 }}")
        b = JournaledBackend(plain(server), journal, retry_s=0)
        b.update(INCREMENT)
        assert counter(b) == 101 and b.online
        server.stop()
        for _ in range(5):
            b.update(INCREMENT)  # queued; the local copy follows
        assert counter(b) == 106 and not b.online
        assert [e.seq for e in b.pending()] == [2, 3, 4, 5, 6]
        server.start()
        # the process dies after the server applied entry 4 but before "done" was written
        real = b.journal.mark_done

        def mark_done(seq: int) -> None:
            if seq == 4:
                raise Crash
            real(seq)

        b.journal.mark_done = mark_done  # type: ignore[method-assign]
        with pytest.raises(Crash):
            b.flush()
        assert counter(plain(server)) == 104
        b.journal.close()  # the crash: nothing else runs
        b2 = JournaledBackend(plain(server), journal, retry_s=0)  # replays at open
        assert b2.pending() == []
        assert counter(plain(server)) == 106  # entry 4 was not applied a second time
        assert counter(b2) == 106
        b2.update(INCREMENT)
        b2.close()
        assert counter(plain(server)) == 107
        assert not plain(server).ask(f"ASK {{ GRAPH <{JOURNAL_GRAPH}> {{ ?s ?p ?o }} }}")
    finally:
        server.stop()


def test_background_replay_when_the_server_comes_back(tmp_path: Path) -> None:
    server = OxigraphServer(tmp_path / "ox")
    try:
        plain(server).update(f"INSERT DATA {{ <{COUNTER}> <{VALUE}> 0 }}")
        b = JournaledBackend(plain(server), tmp_path / "j", retry_s=0.2)
        server.stop()
        for _ in range(3):
            b.update(INCREMENT)
        server.start()
        import time

        deadline = time.monotonic() + 30
        while b.pending() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert b.pending() == [] and counter(plain(server)) == 3
        b.close()
    finally:
        server.stop()


def test_no_server_and_no_snapshot_is_a_clear_error(tmp_path: Path) -> None:
    server = OxigraphServer(tmp_path / "ox")
    server.stop()
    with pytest.raises(StoreError, match="no snapshot"):
        JournaledBackend(plain(server), tmp_path / "j", retry_s=0)


def test_serve_on_a_journaled_remote_store_acknowledges_updates_while_the_server_is_down(
    tmp_path: Path,
) -> None:
    from robot_iface.service import ZenohClient
    from tests.fleet.helpers import ServeProcess, free_port
    from tests.fleet.test_sigkill import episode_update
    from tests.robot_iface.service.helpers import TOKEN, write_config

    server = OxigraphServer(tmp_path / "ox")
    store = f"{server.store}?journal={tmp_path / 'journal'}"
    with SemanticMap.open(server.store) as smap:
        fill_map(smap, 3)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cfg = write_config(tmp_path / "serve.toml")
    serve = ServeProcess("--map", store, "--zenoh-listen", endpoint, "--config", str(cfg))
    try:
        with ZenohClient([endpoint], token=TOKEN, timeout_s=20) as client:
            client.update(episode_update(0))
            server.stop()
            for i in range(1, 6):  # acknowledged: on disk in the journal
                client.update(episode_update(i))
            # reads keep working from the snapshot plus the queued writes
            n = client.select(
                "SELECT (COUNT(?e) AS ?n) WHERE { ?e a <https://w3id.org/artimap#Episode> }"
            )
            assert n["results"]["bindings"][0]["n"]["value"] == "6"
            server.start()
            client.update(episode_update(6))  # the next write sends the queue first
        assert serve.stop() == 0
        ox = plain(server)
        rows = ox.select("SELECT ?e WHERE { ?e a <https://w3id.org/artimap#Episode> }").rows
        assert sorted(int(r["e"]["value"].rsplit("-", 1)[1]) for r in rows) == list(range(7))
        assert not ox.ask(f"ASK {{ GRAPH <{JOURNAL_GRAPH}> {{ ?s ?p ?o }} }}")
    finally:
        serve.stop()
        server.stop()


def test_a_query_too_heavy_for_the_server_is_cut_off_at_the_timeout(tmp_path: Path) -> None:
    import time

    from knowledge._store import StoreUnavailableError, open_backend

    server = OxigraphServer(tmp_path / "ox")
    try:
        with SemanticMap.open(server.store) as smap:
            fill_map(smap, 3)
        backend = open_backend(f"{server.store}?timeout=1")
        heavy = "SELECT * WHERE { ?a ?b ?c . ?d ?e ?f . ?g ?h ?i }"  # ~10^6 x 100 rows
        t0 = time.monotonic()
        with pytest.raises(StoreError, match="did not answer the query within 1 s") as err:
            backend.select(heavy)
        assert not isinstance(err.value, StoreUnavailableError)  # not an outage
        assert time.monotonic() - t0 < 10
        assert backend.ask("ASK { ?s ?p ?o }")  # the server still answers
        with pytest.raises(Exception, match="timeout of a remote store"):
            open_backend(f"{server.store}?timeout=-1")
    finally:
        server.stop()
