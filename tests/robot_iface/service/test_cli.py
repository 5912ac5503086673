"""``artimap serve`` and its clients end to end, each in its own process."""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from articulation.errors import RobotLinkError
from knowledge import SemanticMap
from robot_iface.service import SERVICE_FILE
from tests.robot_iface.service.helpers import REPO, fill_map, free_port, write_config

pytestmark = pytest.mark.net

ARTIMAP = [sys.executable, "-m", "robot_iface.cli"]


def artimap(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*ARTIMAP, *args], cwd=REPO, capture_output=True, text=True, timeout=timeout, check=False
    )


MANY = """
import contextlib, io, json, sys
from robot_iface.cli import main
out = []
for argv in json.loads(sys.argv[1]):
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    out.append([code, o.getvalue(), e.getvalue()])
print(json.dumps(out))
"""


def artimap_many(*commands: list[str]) -> list[tuple[int, str, str]]:
    """Several ``artimap`` commands, one after another, in one client process."""
    proc = subprocess.run(
        [sys.executable, "-c", MANY, json.dumps(list(commands))],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return [tuple(r) for r in json.loads(proc.stdout.strip().splitlines()[-1])]  # type: ignore[misc]


def test_serve_query_viz_and_the_lock(tmp_path: Path) -> None:
    store = tmp_path / "map"
    with SemanticMap.open(str(store)) as smap:
        fill_map(smap, 4)
    cfg = write_config(tmp_path / "serve.toml")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    rrd = tmp_path / "serve.rrd"
    proc = subprocess.Popen(
        [
            *ARTIMAP,
            "serve",
            "--map",
            str(store),
            "--zenoh-listen",
            endpoint,
            "--http",
            "127.0.0.1:0",
            "--config",
            str(cfg),
            "--rrd",
            str(rrd),
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 60)
        line = proc.stdout.readline() if ready else ""
        assert line, (
            proc.stderr.read() if proc.poll() is not None and proc.stderr else "no ready line"
        )
        info = json.loads(line)
        assert info["ready"] and info["http"].startswith("http://127.0.0.1:")
        assert info["zenoh"] == [endpoint]
        assert json.loads((store / SERVICE_FILE).read_text())["pid"] == proc.pid

        q = "SELECT (COUNT(?o) AS ?n) WHERE { ?o a <https://w3id.org/artimap#Drawer> }"
        obj = "https://w3id.org/artimap/data/object/drawer0"
        remote, table, local, bad, write, task, neither = artimap_many(
            ["query", "--zenoh", endpoint, q],
            ["query", "--zenoh", endpoint, "--format", "table", q],
            # the store is held by serve: the query goes to the running service
            ["query", "--map", str(store), "--format", "csv", q],
            ["query", "--zenoh", endpoint, "SELECT WHERE {"],
            ["map", "init", "--map", str(store)],
            ["open", obj, "--zenoh", endpoint, "--robot", "none", "--timeout", "2"],
            ["close", "--zenoh", endpoint, "--timeout", "1"],
        )
        assert remote[0] == 0, remote[2]
        assert json.loads(remote[1])["results"]["bindings"][0]["n"]["value"] == "4"
        assert table[1].split() == ["n", "4"]
        assert local[0] == 0, local[2]
        assert local[1].splitlines() == ["n", "4"]
        assert bad[0] == 2 and "malformed_query" in bad[2]
        assert len(bad[2].strip().splitlines()) == 1
        assert write[0] == 2 and "held by artimap serve" in write[2]
        assert task[0] == 2 and "no reply" in task[2]
        assert neither[0] == 2 and "exactly one of OBJECT and --point" in neither[2]
    finally:
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=30)
    assert code == 0, proc.stderr.read() if proc.stderr else ""
    assert not (store / SERVICE_FILE).exists()
    ents = {str(c.entity_path) for c in RrdReader(rrd).store().stream().to_chunks()}
    assert "/map/test/drawer0/front" in ents and "/map/test/drawer3/handle" in ents

    out = tmp_path / "viz.rrd"
    viz = artimap("viz", "--map", str(store), "--rrd", str(out))
    assert viz.returncode == 0, viz.stderr
    assert viz.stdout.startswith("4 objects")
    ents = {str(c.entity_path) for c in RrdReader(out).store().stream().to_chunks()}
    assert {f"/map/test/drawer{i}/front" for i in range(4)} <= ents


def test_serve_as_a_client_of_a_zenoh_router() -> None:
    """The fleet layout: services and clients meet at a router, not at each other."""
    import zenoh

    from robot_iface.service import ZenohClient, zenoh_config

    router_ep = f"tcp/127.0.0.1:{free_port()}"
    router = zenoh.open(zenoh_config(mode="router", listen=[router_ep]))
    proc = subprocess.Popen(
        [
            *ARTIMAP,
            "serve",
            "--map",
            "memory:",
            "--zenoh-mode",
            "client",
            "--zenoh-connect",
            router_ep,
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 60)
        assert ready and json.loads(proc.stdout.readline())["ready"]
        with ZenohClient([router_ep], timeout_s=10) as c:
            deadline = time.monotonic() + 10
            while True:  # the service's queryable reaches the router a moment after "ready"
                try:
                    res = c.select("ASK { GRAPH ?g { ?s ?p ?o } }")
                    break
                except RobotLinkError:
                    if time.monotonic() > deadline:
                        raise
        assert res["boolean"] is True
    finally:
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=30)
        router.close()
    assert code == 0
