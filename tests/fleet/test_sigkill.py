"""Fault: the process holding the embedded store is SIGKILLed in the middle of a stream of
writes. After a restart the map passes SHACL, every acknowledged write is there and no
episode is half-written (every transaction is atomic and on disk when it is acknowledged)."""

from __future__ import annotations

import random
import sys
import textwrap
import threading
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from articulation.errors import RobotLinkError
from knowledge import EpisodeRecord, SemanticMap
from knowledge._rdf import plan_record
from knowledge._store import data_update
from robot_iface.service import ServiceError, ZenohClient
from tests.fleet.helpers import Proc, ServeProcess, free_port
from tests.robot_iface.service.helpers import TOKEN, fill_map, object_iri, write_config

pytestmark = pytest.mark.net

EP = "https://w3id.org/artimap/data/episode/kill-{}"
T0 = datetime(2026, 1, 1, tzinfo=UTC)


def episode_triples(i: int) -> int:
    """How many triples a complete episode ``i`` has: 9 (10 with a failure mode), plus
    its provenance link."""
    return 10 + i % 2


def episode(i: int) -> EpisodeRecord:
    return EpisodeRecord(
        EP.format(i),
        object_iri(i % 3),
        "open",
        "r1",
        T0 + timedelta(seconds=i),
        T0 + timedelta(seconds=i + 1),
        "failed" if i % 2 else "succeeded",
        failure_mode="slipped_at_start" if i % 2 else None,
        configuration_reached=0.01 * i,
        note=f"write {i}",
    )


def episode_update(i: int) -> str:
    """INSERT DATA of one complete episode (what a planner would send)."""
    plan = plan_record(episode(i))
    return data_update([], [(s, p, o, None) for s, p, o in plan.triples])


def check_map(store: Path, acked: set[int], tried: int) -> set[int]:
    """The map passes SHACL; every acknowledged episode is there; every episode present is
    complete (all its triples). Returns the episodes present."""
    with SemanticMap.open(str(store), create=False) as smap:
        assert smap.validate() == []
        rows = smap.query(
            "SELECT ?e (COUNT(*) AS ?n) WHERE { ?e a <https://w3id.org/artimap#Episode> ; ?p ?o } "
            "GROUP BY ?e"
        )
        assert isinstance(rows, dict)
        present: set[int] = set()
        for r in rows["results"]["bindings"]:
            i = int(r["e"]["value"].rsplit("-", 1)[1])
            assert int(r["n"]["value"]) == episode_triples(i), (i, r["n"])
            assert smap.get_episode(EP.format(i)).note == f"write {i}"
            present.add(i)
    missing = acked - present
    assert not missing, f"acknowledged writes lost: {sorted(missing)}"
    assert present <= set(range(tried))
    return present


class Stream:
    """A thread sending one episode update after another over zenoh until it fails."""

    def __init__(self, endpoint: str, start: int, acked: set[int]) -> None:
        self.endpoint = endpoint
        self.next = start
        self.acked = acked
        self.start = start
        self.errors: list[str] = []
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        with ZenohClient([self.endpoint], token=TOKEN, timeout_s=5) as client:
            i = self.start
            while True:
                self.next = i + 1
                try:
                    client.update(episode_update(i))
                except (RobotLinkError, ServiceError) as exc:
                    self.errors.append(f"{i}: {exc}")
                    return
                self.acked.add(i)  # the reply came: the write is acknowledged
                i += 1

    def wait_for(self, goal: int) -> None:
        deadline = time.monotonic() + 120
        while max(self.acked, default=-1) + 1 < goal:
            assert time.monotonic() < deadline, "the writes did not go through"
            assert self.thread.is_alive(), self.errors
            time.sleep(0.002)

    def stop(self) -> int:
        """Wait for the writer to fail (its service is gone); the next index to use."""
        self.thread.join(timeout=30)
        assert not self.thread.is_alive()
        return self.next


def test_serve_killed_mid_stream_of_zenoh_updates_loses_no_acknowledged_write(
    tmp_path: Path,
) -> None:
    rng = random.Random(20260111)
    store = tmp_path / "map"
    with SemanticMap.open(str(store)) as smap:
        fill_map(smap, 3)
    cfg = write_config(tmp_path / "serve.toml")
    acked: set[int] = set()
    next_i = 0
    rounds = 3
    for round_ in range(rounds):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        serve = ServeProcess("--map", str(store), "--zenoh-listen", endpoint, "--config", str(cfg))
        stream = Stream(endpoint, next_i, acked)
        # a seeded point in the stream: after some acknowledged writes, mid-flight
        stream.wait_for(next_i + rng.randint(15, 40))
        time.sleep(rng.uniform(0.0, 0.02))
        serve.kill()
        next_i = stream.stop()
        assert serve.proc.returncode == -9
        if round_ < rounds - 1:
            continue
    present = check_map(store, acked, next_i)
    print(f"sigkill/zenoh: {rounds} kills, {len(acked)} acknowledged, {len(present)} present")
    # at most the one write in flight at the kill of each round is unacknowledged
    assert len(present - acked) <= rounds
    assert len(acked) >= 45


WRITER = """
import sys
from datetime import UTC, datetime, timedelta
from articulation import Pose
from knowledge import EpisodeRecord, FitQuality, ModelRecord, PrismaticParameters, SemanticMap
sys.path.insert(0, sys.argv[2])
from tests.fleet.test_sigkill import episode
from tests.robot_iface.service.helpers import object_iri
with SemanticMap.open(sys.argv[1], agent="writer") as smap:
    print('{"ready": true}', flush=True)
    i = int(sys.argv[3])
    while True:
        obj = object_iri(i % 3)
        model = ModelRecord(f"{obj}/model/{i}", obj, "prismatic",
                            PrismaticParameters(origin=(0.1 * i, 1.0, 0.8), direction=(1.0, 0.0, 0.0)),
                            range=(0.0, 0.3 + 0.001 * i), source="learned",
                            quality=FitQuality(posterior=0.9, inlier_ratio=0.9, n_poses=50 + i))
        ep = episode(i)
        ep = EpisodeRecord(ep.iri, ep.object, "explore", ep.robot, ep.start, ep.end, ep.outcome,
                           ep.failure_mode, ep.configuration_reached, model.iri, ep.note)
        smap.put(model, ep, robot="r1")   # one transaction: the model and its episode
        print(i, flush=True)
        i += 1
"""


def test_writer_killed_mid_transaction_stream_leaves_whole_episodes(tmp_path: Path) -> None:
    rng = random.Random(7)
    store = tmp_path / "map"
    with SemanticMap.open(str(store)) as smap:
        fill_map(smap, 3)
    acked: set[int] = set()
    start = 0
    for _ in range(3):
        child = Proc(
            [
                sys.executable,
                "-c",
                textwrap.dedent(WRITER),
                str(store),
                str(Path.cwd()),
                str(start),
            ],
            timeout_s=60,
        )
        goal = start + rng.randint(10, 30)
        while len(acked) < goal:
            line = child.readline(60)
            assert line, child.stderr_text()
            acked.add(int(line))  # printed only after put() returned
        time.sleep(rng.uniform(0.0, 0.05))
        child.kill()
        assert len(acked) == goal
        start = goal + 1  # the write in flight at the kill may or may not be there
        with SemanticMap.open(str(store), create=False) as smap:
            assert smap.validate() == []
            for i in acked:
                ep = smap.get_episode(EP.format(i))
                assert ep.model is not None
                model = smap.get_model(ep.model)  # the model of the same transaction
                assert model.quality is not None and model.quality.n_poses == 50 + i
            for ep in smap.episodes():
                if ep.iri.startswith(EP.format("")):
                    assert ep.model is not None and ep.note is not None  # never half-written
                    smap.get_model(ep.model)
