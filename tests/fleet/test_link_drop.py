"""Fault: the zenoh link drops (the router dies and comes back). The service and the
clients reconnect by themselves; a client waiting for a task gets its final status (the
status key is queryable, so a publication lost while the link was down is asked for)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from robot_iface.service import ZenohClient
from tests.fleet.helpers import StubService, ZenohRouter, wait_through_drops
from tests.robot_iface.service.helpers import TOKEN, object_iri, write_config

pytestmark = pytest.mark.net


def test_router_killed_and_restarted_while_a_client_waits_for_its_task(tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "serve.toml")
    router = ZenohRouter()
    endpoint = router.endpoint
    service = StubService(
        "--connect",
        endpoint,
        "--mode",
        "peer",
        "--config",
        str(cfg),
        "--robot",
        "r1",
        "--task-s",
        "3",
    )
    try:
        with ZenohClient([endpoint], token=TOKEN, timeout_s=3) as client:
            deadline = time.monotonic() + 30
            while True:  # the service reaches the router through its connect endpoint
                try:
                    client.select("ASK {}")
                    break
                except Exception:
                    assert time.monotonic() < deadline, "service not reachable via the router"
                    time.sleep(0.2)
            acc = client.task("r1", {"action": "explore", "object": object_iri(0)})
            assert acc["status"] == "accepted"
            time.sleep(1.0)
            assert client.status("r1", acc["task"])["status"] == "running"
            router.kill()  # the link drops for both the client and the service
            time.sleep(4.0)  # the task ends meanwhile: its final publication is lost
            router = ZenohRouter(endpoint)  # back on the same endpoint
            final = wait_through_drops(client, "r1", acc["task"], timeout_s=90)
            assert final["status"] == "succeeded", final
            assert final["episode"]
            # after the drop the client's session works again for everything
            rows = client.select(
                "SELECT ?o WHERE { <"
                + final["episode"]
                + "> <https://w3id.org/artimap#actedOn> ?o }"
            )["results"]["bindings"]
            assert [r["o"]["value"] for r in rows] == [object_iri(0)]
            acc2 = client.task("r1", {"action": "open", "object": object_iri(1)})
            assert client.wait("r1", acc2["task"], timeout_s=60)["status"] == "succeeded"
        print(f"link drop: final status received after {final['_drops']} failed waits")
    finally:
        stats = service.stop_stats()
        router.stop(10)
    assert stats["tasks_run"] == 2
