"""Fleet: two robot processes (``artimap serve --sim kitchen1 --robot-id r1`` / ``r2``) and
one map service share a map in an ``oxigraph serve`` SPARQL server, all connected through a
zenoh router. What r1 learns (an explore task over zenoh), r2 re-opens from the map without
learning: its episode is an ``open`` that used r1's learned model."""

from __future__ import annotations

from pathlib import Path

import pytest

from knowledge import SemanticMap
from robot_iface.service import ZenohClient
from tests.fleet.helpers import OxigraphServer, ServeProcess, ZenohRouter, wait_through_drops
from tests.robot_iface.service.helpers import TOKEN, write_config

pytestmark = [pytest.mark.net, pytest.mark.sim, pytest.mark.slow]

DRAWER = "https://w3id.org/artimap/data/kitchen1/drawer_top_left"


def test_what_r1_learns_r2_reopens_from_the_shared_map(tmp_path: Path) -> None:
    cfg = str(write_config(tmp_path / "serve.toml"))
    server = OxigraphServer(tmp_path / "ox")
    router = ZenohRouter()
    procs: list[ServeProcess] = []
    try:
        common = ["--map", server.store, "--zenoh-connect", router.endpoint, "--config", cfg]
        procs.append(ServeProcess(*common))  # the map service
        # robots start one after the other: each writes the kitchen's prior map if missing
        for rid in ("r1", "r2"):
            procs.append(
                ServeProcess(*common, "--sim", "kitchen1", "--robot-id", rid, "--robot-only")
            )
            assert procs[-1].info["robot"] == rid
        with ZenohClient([router.endpoint], token=TOKEN, timeout_s=20) as client:
            # only the map service answers the map's keys (an update is applied once)
            replies = client.request("artimap/kb/sparql", "ASK { ?s ?p ?o }")
            assert len(replies) == 1, replies
            acc = client.task("r1", {"action": "explore", "object": DRAWER})
            learned = wait_through_drops(client, "r1", acc["task"], timeout_s=600)
            assert learned["status"] == "succeeded", learned
            with SemanticMap.open(server.store, create=False) as smap:
                model = smap.current_model(DRAWER)
                assert model is not None and model.source == "learned"
                assert model.kind == "prismatic"
                before = {e.iri for e in smap.episodes(DRAWER)}
                assert {e.robot for e in smap.episodes(DRAWER)} == {"r1"}
            acc = client.task("r2", {"action": "open", "object": DRAWER})
            opened = wait_through_drops(client, "r2", acc["task"], timeout_s=600)
        with SemanticMap.open(server.store, create=False) as smap:
            new = [e for e in smap.episodes(DRAWER) if e.iri not in before]
            # r2 did not learn: one open episode that followed r1's model, model unchanged
            assert [(e.robot, e.action) for e in new] == [("r2", "open")], new
            assert new[0].model == model.iri
            assert new[0].iri == opened["episode"]
            current = smap.current_model(DRAWER)
            assert current is not None and current.iri == model.iri
            assert smap.validate() == []
        if opened["status"] == "failed":  # a failed re-open is classified (docs/skills.md)
            assert opened["failure_mode"], opened
        print(f"fleet: r1 explore {learned['status']}, r2 open {opened['status']}")
    finally:
        for p in reversed(procs):
            p.stop(60)
        router.stop(10)
        server.stop()
