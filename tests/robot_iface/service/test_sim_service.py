"""``artimap serve --sim``: a simulated robot behind the zenoh service (separate processes)."""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
from collections.abc import Iterator

import pytest

from tests.robot_iface.service.helpers import REPO, TOKEN, free_port, run_client, write_config

pytestmark = [pytest.mark.net, pytest.mark.sim]


class Served:
    def __init__(self, proc: subprocess.Popen[str], endpoint: str, info: dict) -> None:
        self.proc = proc
        self.endpoint = endpoint
        self.info = info


@pytest.fixture(scope="module")
def sim_service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    tmp = tmp_path_factory.mktemp("simcfg")
    cfg = write_config(tmp / "serve.toml")
    rrd = tmp / "serve.rrd"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "robot_iface.cli",
            "serve",
            "--map",
            "memory:",
            "--zenoh-listen",
            endpoint,
            "--sim",
            "kitchen1",
            "--robot-id",
            "pr2",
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
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], 120)
    line = proc.stdout.readline() if ready else ""
    if not line:
        proc.kill()
        pytest.fail(f"serve --sim did not start: {proc.communicate()[1]}")
    yield Served(proc, endpoint, json.loads(line))
    proc.send_signal(signal.SIGTERM)
    code = proc.wait(timeout=60)
    assert code == 0, proc.stderr.read() if proc.stderr else ""
    # the served robot's recording: the kitchen's map, the robot, the tasks' outcomes
    from rerun.chunk import RrdReader

    ents = {str(c.entity_path) for c in RrdReader(rrd).store().stream().to_chunks()}
    assert {"/robot/base", "/robot/gripper", "/log"} <= ents, sorted(ents)
    # served tasks log the pulling force and camera frames (TaskRobot)
    assert {"/plots/force", "/robot/camera/rgb", "/robot/camera/depth"} <= ents, sorted(ents)
    assert "/map/kitchen1/drawer_top_left/front" in ents


def test_sim_robot_state_is_published_at_10_hz(sim_service: Served) -> None:
    assert sim_service.info["robot"] == "pr2"
    proc = run_client(
        """
import json, sys, time
from robot_iface.service import ZenohClient
with ZenohClient([sys.argv[1]], timeout_s=10) as c:
    got = []
    sub = c.session.declare_subscriber("artimap/robot/pr2/state", lambda s: got.append(json.loads(s.payload.to_bytes())))
    time.sleep(1.5)
    sub.undeclare()
    n = c.select("SELECT (COUNT(?o) AS ?n) WHERE { ?o a <https://w3id.org/artimap#ArticulatedObject> }")
print(json.dumps({"states": got, "objects": n["results"]["bindings"][0]["n"]["value"]}))
""",
        sim_service.endpoint,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["objects"] == "6"  # kitchen1's prior map was written into the served map
    states = out["states"]
    assert 11 <= len(states) <= 19
    last = states[-1]
    assert last["robot"] == "pr2" and len(last["arm"]["position"]) == 7
    assert set(last["base"]) == {"x", "y", "yaw"}
    assert set(last["gripper"]) == {"width", "X_base_gripper", "X_world_gripper"}
    assert TOKEN


def test_explore_a_drawer_over_zenoh_with_progress_state_events_and_episode(
    sim_service: Served,
) -> None:
    drawer = "https://w3id.org/artimap/data/kitchen1/drawer_top_left"
    proc = run_client(
        f"""
import json, sys, time, queue
from robot_iface.service import ZenohClient
out = {{}}
with ZenohClient([sys.argv[1]], token=sys.argv[2], timeout_s=20) as c:
    states, events = [], []
    s1 = c.session.declare_subscriber("artimap/robot/pr2/state", lambda s: states.append(json.loads(s.payload.to_bytes())))
    s2 = c.session.declare_subscriber("artimap/kb/events", lambda s: events.append(json.loads(s.payload.to_bytes())))
    time.sleep(0.3)
    acc = c.task("pr2", {{"action": "explore", "object": {drawer!r}}})
    t0 = time.time()
    seen = []
    final = c.wait("pr2", acc["task"], timeout_s=300, on_status=seen.append)
    took = time.time() - t0
    time.sleep(0.3)
    s1.undeclare(); s2.undeclare()
    out["accepted"] = acc
    out["final"] = final
    out["statuses"] = sorted({{s["status"] for s in seen}})
    out["state_rate"] = len(states) / max(took, 1e-9)
    out["bases"] = len({{json.dumps(s["base"]) for s in states}})
    out["events"] = [e for e in events if e.get("object") == {drawer!r}]
    ep = final.get("episode")
    if ep:
        q = "SELECT ?o ?outcome WHERE {{ <" + ep + "> <https://w3id.org/artimap#actedOn> ?o ; <https://w3id.org/artimap#outcome> ?outcome }}"
        out["episode"] = c.select(q)["results"]["bindings"]
print(json.dumps(out))
""",
        sim_service.endpoint,
        TOKEN,
        timeout=400,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["accepted"]["status"] == "accepted" and out["accepted"]["object"] == drawer
    final = out["final"]
    assert final["status"] in {"succeeded", "failed"}, final
    assert "running" in out["statuses"]
    if final["status"] == "failed":
        assert final["failure_mode"] or final["message"]
    # the robot's state kept coming while the task drove it, and the robot moved
    assert out["state_rate"] > 5, out["state_rate"]
    assert out["bases"] > 1
    # the episode is in the map, and its write was announced on kb/events
    assert final["episode"], final
    assert [b["o"]["value"] for b in out["episode"]] == [drawer]
    assert any(e["event"] == "episode_recorded" for e in out["events"]), out["events"]


def test_open_and_close_the_explored_drawer_over_zenoh(sim_service: Served) -> None:
    """After the explore above, open (half way) and close the drawer from the map."""
    drawer = "https://w3id.org/artimap/data/kitchen1/drawer_top_left"
    proc = run_client(
        f"""
import json, sys
from robot_iface.service import ZenohClient
out = {{}}
with ZenohClient([sys.argv[1]], token=sys.argv[2], timeout_s=20) as c:
    for action, extra in (("open", {{"to": 0.5}}), ("close", {{}})):
        acc = c.task("pr2", {{"action": action, "object": {drawer!r}, **extra}})
        seen = []
        final = c.wait("pr2", acc["task"], timeout_s=300, on_status=seen.append)
        q = ("SELECT ?action WHERE {{ <" + str(final.get("episode")) + "> "
             "<https://w3id.org/artimap#action> ?action }}")
        rows = c.select(q)["results"]["bindings"] if final.get("episode") else []
        out[action] = {{"final": final, "statuses": sorted({{s["status"] for s in seen}}),
                       "actions": [r["action"]["value"] for r in rows]}}
print(json.dumps(out))
""",
        sim_service.endpoint,
        TOKEN,
        timeout=700,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    for action in ("open", "close"):
        final = out[action]["final"]
        assert final["status"] in {"succeeded", "failed"}, final
        assert "running" in out[action]["statuses"]
        if final["status"] == "failed":  # a failed attempt is classified (docs/skills.md)
            assert final["failure_mode"] or final["message"], final
        assert final["episode"], final
        assert out[action]["actions"], final  # the episode is in the map


def test_cancel_a_running_task_over_zenoh_stops_it_safely(sim_service: Served) -> None:
    door = "https://w3id.org/artimap/data/kitchen1/cabinet_door_middle"
    proc = run_client(
        f"""
import json, sys, time
from robot_iface.service import ZenohClient
out = {{}}
with ZenohClient([sys.argv[1]], token=sys.argv[2], timeout_s=20) as c:
    acc = c.task("pr2", {{"action": "explore", "object": {door!r}}})
    deadline = time.time() + 120
    while c.status("pr2", acc["task"])["status"] != "running" and time.time() < deadline:
        time.sleep(0.1)
    time.sleep(8.0)  # the robot is busy: placing its base, looking, reaching
    out["cancel"] = c.task("pr2", {{"action": "cancel", "task": acc["task"]}})
    t0 = time.time()
    out["final"] = c.wait("pr2", acc["task"], timeout_s=120)
    out["stop_s"] = time.time() - t0
    states = []
    sub = c.session.declare_subscriber("artimap/robot/pr2/state", lambda s: states.append(json.loads(s.payload.to_bytes())))
    t1 = time.time()
    while len(states) < 2 and time.time() - t1 < 20:
        time.sleep(0.1)
    sub.undeclare()
    out["state"] = states[-1]
    ep = out["final"].get("episode")
    if ep:
        q = "SELECT ?outcome ?note WHERE {{ <" + ep + "> <https://w3id.org/artimap#outcome> ?outcome ; <https://w3id.org/artimap#note> ?note }}"
        out["episode"] = c.select(q)["results"]["bindings"]
print(json.dumps(out))
""",
        sim_service.endpoint,
        TOKEN,
        timeout=400,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    final = out["final"]
    assert final["status"] == "cancelled", final
    assert "cancelled on request" in final["message"], final
    # the safe stop (open, back off, retract) takes seconds of robot time, not the task's rest
    assert out["stop_s"] < 60, out["stop_s"]
    assert out["state"]["gripper"]["width"] > 0.07
    [row] = out["episode"]
    assert row["outcome"]["value"] == "https://w3id.org/artimap#Cancelled"
    assert "safe stop: gripper opened" in row["note"]["value"]
