"""The zenoh service, from client processes on loopback (multicast scouting off)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.robot_iface.service.helpers import (
    READ_TOKEN,
    TOKEN,
    ServerProcess,
    free_port,
    run_client,
    write_config,
)

pytestmark = pytest.mark.net


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServerProcess]:
    cfg = write_config(tmp_path_factory.mktemp("zcfg") / "serve.toml")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    srv = ServerProcess(
        "tests.robot_iface.service.fake_server", "--zenoh", endpoint, "--config", str(cfg)
    )
    srv.endpoint = endpoint  # type: ignore[attr-defined]
    yield srv
    code = srv.stop()
    assert code == 0, srv.stderr


def client(server: ServerProcess, body: str, *extra: str) -> dict:
    code = (
        "import json, sys, time, urllib.request, urllib.parse\n"
        "from robot_iface.service import ZenohClient, ServiceError\n"
        "from articulation.errors import RobotLinkError\n"
        "endpoint, http, token, read_token = sys.argv[1:5]\n"
        "out = {}\n"
        "def err(fn):\n"
        "    try:\n"
        "        fn()\n"
        "    except ServiceError as e:\n"
        "        return e.code\n"
        "    except RobotLinkError:\n"
        "        return 'no_reply'\n"
        "    return 'ok'\n" + body + "\nprint(json.dumps(out))\n"
    )
    proc = run_client(
        code,
        server.endpoint,  # type: ignore[attr-defined]
        server.info["http"],
        TOKEN,
        READ_TOKEN,
        *extra,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


COUNT = "SELECT (COUNT(?o) AS ?n) WHERE { ?o a <https://w3id.org/artimap#Drawer> }"


def test_sparql_over_zenoh_matches_http_and_bad_requests_get_errors(server: ServerProcess) -> None:
    out = client(
        server,
        f"""
with ZenohClient([endpoint], timeout_s=10) as c:
    q = {COUNT!r}
    out["zenoh"] = c.select(q)
    url = http + "/sparql?query=" + urllib.parse.quote(q)
    out["http"] = json.loads(urllib.request.urlopen(url, timeout=10).read())
    enc, body = c.sparql("CONSTRUCT {{ ?o a ?t }} WHERE {{ ?o a ?t }} LIMIT 3")
    out["construct"] = [enc, body.decode()]
    enc, body = c.sparql("SELECT ?o WHERE {{ ?o a <https://w3id.org/artimap#Drawer> }} LIMIT 2", format="csv")
    out["csv"] = [enc, body.decode()]
    out["errors"] = {{
        "malformed": err(lambda: c.sparql("SELECT WHERE {{")),
        "update_as_query": err(lambda: c.sparql("INSERT DATA {{ <a:b> <a:c> <a:d> }}")),
        "empty": err(lambda: c.sparql("")),
        "not_utf8": err(lambda: c.request("artimap/kb/sparql", b"\\xff\\xfe")),
        "bad_format": err(lambda: c.sparql("ASK {{}}", format="png")),
        "too_many": err(lambda: c.sparql("SELECT * WHERE {{ GRAPH ?g {{ ?s ?p ?o }} }}")),
        "update_no_token": err(lambda: c.update("INSERT DATA {{ <a:b> <a:c> <a:d> }}")),
    }}
    out["after"] = c.select(q)
""",
    )
    n = out["zenoh"]["results"]["bindings"][0]["n"]["value"]
    assert n == "12"
    assert out["zenoh"] == out["http"]
    assert out["construct"][0].startswith("text/turtle") and out["construct"][1].strip()
    assert out["csv"][0].startswith("text/csv") and out["csv"][1].startswith("o\r\n")
    assert out["errors"] == {
        "malformed": "malformed_query",
        "update_as_query": "update_not_allowed",
        "empty": "bad_request",
        "not_utf8": "bad_request",
        "bad_format": "not_acceptable",
        "too_many": "too_many_results",
        "update_no_token": "unauthorised",
    }
    assert out["after"] == out["zenoh"]
    assert server.alive()


def test_updates_need_a_token_and_publish_events(server: ServerProcess) -> None:
    obj = "https://w3id.org/artimap/data/object/drawer5"
    out = client(
        server,
        f"""
import queue
events = queue.Queue()
def count(c):
    return int(c.select({COUNT!r})["results"]["bindings"][0]["n"]["value"])
with ZenohClient([endpoint], timeout_s=10) as anon, \\
     ZenohClient([endpoint], token=read_token, timeout_s=10) as viewer, \\
     ZenohClient([endpoint], token=token, timeout_s=10) as planner:
    sub = anon.session.declare_subscriber("artimap/kb/events", lambda s: events.put(json.loads(s.payload.to_bytes())))
    time.sleep(0.3)
    before = count(anon)
    delete_all = "DELETE WHERE {{ ?o a <https://w3id.org/artimap#Drawer> ; ?p ?v }}"
    out["anon"] = err(lambda: anon.update(delete_all))
    out["viewer"] = err(lambda: viewer.update(delete_all))
    out["unchanged"] = count(anon) == before
    out["bad_update"] = err(lambda: planner.update("INSERT DATA {{ broken"))
    out["shape"] = err(lambda: planner.update(
        'INSERT DATA {{ <{obj}/pose> <https://w3id.org/artimap#qw> "3.0"^^<http://www.w3.org/2001/XMLSchema#double> }}'))
    out["unchanged2"] = count(anon) == before
    out["ok"] = err(lambda: planner.update(
        'DELETE {{ <{obj}> <https://w3id.org/artimap#label> ?l }} '
        'INSERT {{ <{obj}> <https://w3id.org/artimap#label> "renamed" }} '
        'WHERE {{ <{obj}> <https://w3id.org/artimap#label> ?l }}'))
    got = []
    deadline = time.time() + 5
    while time.time() < deadline and not any(e.get("object") == {obj!r} for e in got):
        try:
            got.append(events.get(timeout=0.5))
        except queue.Empty:
            pass
    out["events"] = got
""",
    )
    assert out["anon"] == "unauthorised"
    assert out["viewer"] == "forbidden"
    assert out["unchanged"] and out["unchanged2"]
    assert out["bad_update"] == "malformed_query"
    assert out["shape"] == "shape_violation"
    assert out["ok"] == "ok"
    assert any(e["event"] == "object_written" and e["object"] == obj for e in out["events"])


def test_tasks_progress_results_queue_and_cancel(server: ServerProcess) -> None:
    out = client(
        server,
        """
with ZenohClient([endpoint], token=token, timeout_s=10) as c, ZenohClient([endpoint], timeout_s=10) as anon:
    drawer = "https://w3id.org/artimap/data/object/drawer"
    out["no_token"] = err(lambda: anon.task("r1", {"action": "open", "object": drawer + "3"}))
    acc = c.task("r1", {"action": "open", "object": drawer + "3", "to": 0.5})
    out["accepted"] = acc
    seen = []
    out["final"] = c.wait("r1", acc["task"], timeout_s=30, on_status=seen.append)
    out["seen"] = [(s["status"], s.get("progress")) for s in seen]
    out["latest"] = c.status("r1", acc["task"])
    # a point designates the nearest object (drawer 2 is at x = 1.0)
    near = c.task("r1", {"action": "close", "point": [1.02, 0.9, 0.8]})
    out["near"] = near
    # one at a time: the second task waits, and is cancelled before it starts
    a = c.task("r1", {"action": "explore", "object": drawer + "0"})
    b = c.task("r1", {"action": "explore", "object": drawer + "1"})
    out["queued_position"] = b["position"]
    out["cancel_b"] = c.cancel("r1", b["task"])["status"]
    out["a_final"] = c.wait("r1", a["task"], timeout_s=30)["status"]
    out["b_final"] = c.status("r1", b["task"])["status"]
    # a running task stops safely when cancelled
    r = c.task("r1", {"action": "explore", "object": drawer + "4"})
    time.sleep(0.1)
    c.cancel("r1", r["task"])
    out["running_cancel"] = c.wait("r1", r["task"], timeout_s=30)["status"]
    out["near_final"] = c.wait("r1", near["task"], timeout_s=30)
    out["failed"] = c.wait("r1", c.task("r1", {"action": "open", "object": drawer + "11"})["task"], timeout_s=30)
    # the state stream: ~10 Hz
    ticks = []
    sub = c.session.declare_subscriber("artimap/robot/r1/state", lambda s: ticks.append(json.loads(s.payload.to_bytes())))
    time.sleep(1.0)
    sub.undeclare()
    out["state_rate"] = len(ticks)
    out["state_sample"] = ticks[-1] if ticks else None
""",
    )
    assert out["no_token"] == "unauthorised"
    assert out["accepted"]["status"] == "accepted" and out["accepted"]["key"].startswith(
        "artimap/robot/r1/tasks/"
    )
    final = out["final"]
    assert final["status"] == "succeeded" and final["episode"].startswith("https://")
    assert final["object"].endswith("drawer3")
    states = [s for s, _ in out["seen"]]
    assert states[-1] == "succeeded" and "running" in states
    progress = [p for s, p in out["seen"] if s == "running" and p]
    assert progress == sorted(progress) and len(progress) >= 2
    assert out["latest"] == final
    assert out["near"]["object"].endswith("drawer2")
    assert out["queued_position"] >= 1
    assert out["cancel_b"] == "cancelled" and out["b_final"] == "cancelled"
    assert out["a_final"] == "succeeded"
    assert out["running_cancel"] == "cancelled"
    assert out["near_final"]["status"] == "succeeded"
    assert out["failed"]["status"] == "failed"
    assert out["failed"]["failure_mode"] == "too_heavy_at_start"
    assert 7 <= out["state_rate"] <= 13
    assert out["state_sample"]["robot"] == "r1"


def test_cli_task_waits_shows_progress_and_records(server: ServerProcess, tmp_path: Path) -> None:
    import subprocess
    import sys

    from rerun.chunk import RrdReader

    from tests.robot_iface.service.helpers import REPO

    rrd = tmp_path / "task.rrd"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "robot_iface.cli",
            "open",
            "https://w3id.org/artimap/data/object/drawer7",
            "--to",
            "0.3",
            "--zenoh",
            server.endpoint,  # type: ignore[attr-defined]
            "--robot",
            "r1",
            "--wait",
            "--rrd",
            str(rrd),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        env={**__import__("os").environ, "ARTIMAP_TOKEN": TOKEN},
    )
    assert res.returncode == 0, res.stderr
    final = json.loads(res.stdout)
    assert final["status"] == "succeeded" and final["request"]["to"] == 0.3
    assert "[running]" in res.stderr and "%" in res.stderr
    ents = {str(c.entity_path) for c in RrdReader(rrd).store().stream().to_chunks()}
    assert {"/log", "/robot/base", "/robot/gripper"} <= ents
    failed = subprocess.run(
        [
            sys.executable,
            "-m",
            "robot_iface.cli",
            "close",
            "--point",
            "5.5",
            "1.0",
            "0.8",
            "--zenoh",
            server.endpoint,  # type: ignore[attr-defined]
            "--robot",
            "r1",
            "--wait",
            "--token",
            TOKEN,
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert failed.returncode == 1, failed.stderr  # drawer 11 fails (too heavy) in the fake robot
    assert json.loads(failed.stdout)["failure_mode"] == "too_heavy_at_start"


BAD_TASKS = [
    ("not json", "invalid_json"),
    ("[1, 2]", "bad_request"),
    ('{"action": 3}', "bad_request"),
    ('{"action": "fly", "object": "https://x/y"}', "unknown_action"),
    ('{"action": "open"}', "bad_request"),
    ('{"action": "open", "object": "https://x/y", "point": [0, 0, 0]}', "bad_request"),
    ('{"action": "open", "object": 7}', "bad_request"),
    ('{"action": "open", "object": "no iri"}', "bad_request"),
    ('{"action": "open", "object": "https://x/y> } ; DROP ALL ; #"}', "bad_request"),
    (
        '{"action": "open", "object": "https://w3id.org/artimap/data/object/nothing"}',
        "unknown_object",
    ),
    ('{"action": "open", "point": [1, 2]}', "bad_request"),
    ('{"action": "open", "point": [1, 2, NaN]}', "bad_request"),
    ('{"action": "open", "point": [50, 50, 50]}', "unknown_object"),
    ('{"action": "open", "object": "https://x/y", "to": 2}', "bad_request"),
    ('{"action": "close", "object": "https://x/y", "to": 0.5}', "bad_request"),
    ('{"action": "open", "object": "https://x/y", "speed": 1}', "bad_request"),
    ('{"action": "cancel", "task": "nope"}', "unknown_task"),
    ('{"action": "cancel"}', "bad_request"),
]


def test_bad_task_requests_get_error_replies(server: ServerProcess) -> None:
    out = client(
        server,
        f"""
with ZenohClient([endpoint], token=token, timeout_s=10) as c:
    out["codes"] = [err(lambda p=p: c.request("artimap/robot/r1/task", p, auth=True)) for p, _ in {BAD_TASKS!r}]
    out["unknown_status"] = err(lambda: c.status("r1", "nope"))
    out["no_robot"] = err(lambda: c.task("r9", {{"action": "open", "object": "https://x/y"}}))
    out["still"] = c.select("ASK {{ ?s ?p ?o }}")["boolean"]
""",
    )
    assert out["codes"] == [code for _, code in BAD_TASKS]
    assert out["unknown_status"] == "unknown_task"
    assert out["no_robot"] == "no_reply"
    assert out["still"] is True
    assert server.alive()


def test_prefix_is_configurable(tmp_path: Path) -> None:
    cfg = write_config(tmp_path / "serve.toml", extra='[zenoh]\nprefix = "site3/kitchen"\n')
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    srv = ServerProcess(
        "tests.robot_iface.service.fake_server", "--zenoh", endpoint, "--config", str(cfg)
    )
    srv.endpoint = endpoint  # type: ignore[attr-defined]
    try:
        out = client(
            srv,
            """
with ZenohClient([endpoint], prefix="site3/kitchen", timeout_s=5) as c:
    out["ask"] = c.select("ASK { ?s ?p ?o }")["boolean"]
with ZenohClient([endpoint], timeout_s=1) as c:
    out["default_prefix"] = err(lambda: c.select("ASK { ?s ?p ?o }"))
""",
        )
    finally:
        assert srv.stop() == 0, srv.stderr
    assert out == {"ask": True, "default_prefix": "no_reply"}


def test_shipped_zenoh_acl_config_authorises_by_user(tmp_path: Path) -> None:
    configs = Path(__file__).resolve().parents[3] / "docs" / "configs"
    for name in (
        "serve-acl.toml",
        "zenoh-acl.json5",
        "zenoh-users.txt",
        "zenoh-operator.json5",
        "zenoh-viewer.json5",
    ):
        text = (configs / name).read_text(encoding="utf-8")
        # the dictionary path is relative to the service's working directory: pin it here
        text = text.replace('"zenoh-users.txt"', json.dumps(str(tmp_path / "zenoh-users.txt")))
        (tmp_path / name).write_text(text, encoding="utf-8")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    srv = ServerProcess(
        "tests.robot_iface.service.fake_server",
        "--zenoh",
        endpoint,
        "--config",
        str(tmp_path / "serve-acl.toml"),
        "--step-s",
        "0.01",
    )
    srv.endpoint = endpoint  # type: ignore[attr-defined]
    try:
        out = client(
            srv,
            f"""
from pathlib import Path
d = Path({str(tmp_path)!r})
q = {COUNT!r}
def count(c):
    return int(c.select(q)["results"]["bindings"][0]["n"]["value"])
drop = "DELETE WHERE {{ ?o a <https://w3id.org/artimap#Drawer> ; ?p ?v }}"
obj = "https://w3id.org/artimap/data/object/drawer1"
with ZenohClient([endpoint], config_file=d / "zenoh-viewer.json5", timeout_s=2) as viewer:
    out["viewer_query"] = count(viewer)
    out["viewer_update"] = err(lambda: viewer.update(drop))
    out["viewer_task"] = err(lambda: viewer.task("r1", {{"action": "open", "object": obj}}))
    out["after_viewer"] = count(viewer)
with ZenohClient([endpoint], config_file=d / "zenoh-operator.json5", timeout_s=10) as op:
    t = op.task("r1", {{"action": "open", "object": obj}})
    out["operator_task"] = op.wait("r1", t["task"], timeout_s=20)["status"]
    out["operator_update"] = err(lambda: op.update(
        'DELETE {{ <' + obj + '> <https://w3id.org/artimap#label> ?l }} '
        'INSERT {{ <' + obj + '> <https://w3id.org/artimap#label> "by operator" }} '
        'WHERE {{ <' + obj + '> <https://w3id.org/artimap#label> ?l }}'))
try:
    ZenohClient([endpoint], timeout_s=2).close()
    out["anonymous"] = "connected"
except RobotLinkError:
    out["anonymous"] = "refused"
""",
        )
    finally:
        assert srv.stop() == 0, srv.stderr
    assert out["viewer_query"] == 12 and out["after_viewer"] == 12
    assert out["viewer_update"] == "no_reply" and out["viewer_task"] == "no_reply"
    assert out["operator_task"] == "succeeded"
    assert out["operator_update"] == "ok"
    assert out["anonymous"] == "refused"
