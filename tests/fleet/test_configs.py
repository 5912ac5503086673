"""The deployment configs shipped in docs/configs/ load, and the several-sites layout
works: a robot process (a client of site A's router, with building-robot.toml and
robot-zenoh.json5) serves a task to a client of site B's router (site-router.json5, linked
to A's building-router.json5)."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import pytest
import zenoh

from articulation.errors import RobotLinkError
from robot_iface.service import ServiceError, ZenohClient, load_config
from tests.fleet.helpers import REPO, StubService, ZenohRouter, wait_through_drops
from tests.robot_iface.service.helpers import object_iri

pytestmark = pytest.mark.net

CONFIGS = REPO / "docs" / "configs"


def test_every_shipped_config_loads() -> None:
    tomls = sorted(CONFIGS.glob("*.toml"))
    json5s = sorted(CONFIGS.glob("*.json5"))
    assert {p.name for p in tomls} >= {"building-map.toml", "building-robot.toml"}
    assert {p.name for p in json5s} >= {
        "building-router.json5",
        "site-router.json5",
        "robot-zenoh.json5",
    }
    for path in tomls:
        cfg = load_config(path)
        if cfg.zenoh_config_file is not None:
            assert cfg.zenoh_config_file.is_file(), path
    for path in json5s:
        zenoh.Config.from_file(str(path))  # raises on a bad key or value


def _endpoint_free(path: Path, dest: Path, connect: list[str]) -> Path:
    """A copy of the zenoh config ``path`` whose connect endpoints are ``connect``."""
    text = path.read_text(encoding="utf-8")
    text = re.sub(r'endpoints: \["tcp/[a-z.-]+:7447"\]', f"endpoints: {json.dumps(connect)}", text)
    dest.write_text(text, encoding="utf-8")
    return dest


def test_two_sites_linked_routers_reach_a_robot_of_the_other_site(tmp_path: Path) -> None:
    site_a = ZenohRouter(config_file=CONFIGS / "building-router.json5")
    site_b = ZenohRouter(
        connect=(site_a.endpoint,),
        config_file=_endpoint_free(
            CONFIGS / "site-router.json5", tmp_path / "site-router.json5", [site_a.endpoint]
        ),
    )
    # the robot's serve config and zenoh session config, as shipped, pointed at site A
    _endpoint_free(CONFIGS / "robot-zenoh.json5", tmp_path / "robot-zenoh.json5", [site_a.endpoint])
    (tmp_path / "building-robot.toml").write_text(
        (CONFIGS / "building-robot.toml").read_text(encoding="utf-8"), encoding="utf-8"
    )
    token = next(c.token for c in load_config(tmp_path / "building-robot.toml").credentials)
    robot = StubService(
        "--mode", "client", "--config", str(tmp_path / "building-robot.toml"),
        "--robot", "r1", "--task-s", "0.5",
    )  # fmt: skip
    try:
        with ZenohClient([site_b.endpoint], token=token, timeout_s=5) as client:
            acc = None
            for _ in range(60):  # the routers learn the robot's keys
                try:
                    acc = client.task("r1", {"action": "open", "object": object_iri(0)})
                    break
                except (RobotLinkError, ServiceError):
                    time.sleep(0.5)
            assert acc is not None and acc["status"] == "accepted"
            final = wait_through_drops(client, "r1", acc["task"], timeout_s=60)
            assert final["status"] == "succeeded"
            n = client.select("SELECT (COUNT(*) AS ?n) WHERE { ?s ?p ?o }")
            assert int(n["results"]["bindings"][0]["n"]["value"]) > 0
    finally:
        stats = robot.stop_stats()
        site_b.stop(10)
        site_a.stop(10)
    assert stats["tasks_run"] == 1
