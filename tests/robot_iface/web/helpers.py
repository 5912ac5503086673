"""A served simulated kitchen with the operator page, and ground-truth pixels (tests only)."""

from __future__ import annotations

import json
import sys
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from articulation import Pose
from robot_iface.service import ServeOptions, Service
from robot_iface.service._config import Credential, ServiceConfig
from robot_iface.service._serve import RobotThread
from robot_iface.service._web import OperatorWeb, mount_operator, project_points
from robot_iface.sim import SimConfig, SimRobot

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sim"))
from helpers import stand_in_front

TOKEN = "operator-test-token"


@dataclass
class Served:
    service: Service
    robot: RobotThread
    web: OperatorWeb
    url: str

    def get(self, path: str) -> Any:
        with urllib.request.urlopen(self.url + path, timeout=60) as resp:
            return json.load(resp)

    def post(self, path: str, data: dict[str, Any], *, token: str | None = TOKEN) -> Any:
        """(status, JSON answer) of a command."""
        headers = {"Content-Type": "application/json"}
        if token:
            headers["Authorization"] = f"Bearer {token}"
        req = urllib.request.Request(
            self.url + path, json.dumps(data).encode(), headers, method="POST"
        )
        try:
            with urllib.request.urlopen(req, timeout=60) as resp:
                return resp.status, json.load(resp)
        except urllib.error.HTTPError as err:
            return err.code, json.load(err)

    def sim(self, fn: Any) -> Any:
        """``fn(sim_robot)`` in the robot's thread (ground truth: evaluation only)."""
        return self.robot.run(fn)

    def opening(self, object_id: str) -> float:
        return float(self.sim(lambda r: r.world.opening(object_id)))

    def stand_in_front(self, object_id: str, distance_m: float) -> None:
        """Put the robot in front of an object, looking at it (test set-up, ground truth)."""

        def place(r: SimRobot) -> None:
            stand_in_front(r, object_id, distance_m=distance_m)
            r.point_head(r.world.kitchen.object(object_id).X_world_object().position)

        self.sim(place)


@contextmanager
def served_kitchen(kitchen: str, *, seed: int = 0) -> Iterator[Served]:
    """HTTP on a free loopback port, no zenoh, an in-memory map, a simulated robot."""
    cfg = ServiceConfig(credentials=(Credential("operator", TOKEN, frozenset({"task"})),))
    service = Service(ServeOptions(map="memory:", http="127.0.0.1:0", zenoh=False, config=cfg))
    robot = RobotThread(lambda: SimRobot(SimConfig(kitchen=kitchen, seed=seed)))
    try:
        web = mount_operator(service, robot)
        assert web is not None and service.http is not None
        yield Served(service, robot, web, service.http.url)
        web.close()
    finally:
        service.close()
        robot.close()


def camera(frame: dict[str, Any]) -> tuple[Any, Pose]:
    cam = frame["camera"]
    X = cam["X_world_camera"]
    return np.array(cam["K"]), Pose(np.array(X["position"]), np.array(X["quaternion"]))


def truth_pixels(served: Served, frame: dict[str, Any], object_id: str) -> dict[str, Any]:
    """Ground-truth pixels of an object in a frame: top-left and bottom-right corners of its
    closed front and its handle now."""

    def read(r: SimRobot) -> tuple[Pose, float, float, Pose]:
        o = r.world.kitchen.object(object_id)
        return o.X_world_object(), o.width_m, o.height_m, r.world.handle_pose(object_id)

    X, w, h, X_handle = served.sim(read)
    R, c = X.rotation_matrix(), X.position
    y, z = R[:, 1], R[:, 2]
    corners = np.array([c - y * w / 2 + z * h / 2, c + y * w / 2 - z * h / 2])
    K, X_cam = camera(frame)
    px = project_points(corners, K, X_cam)
    handle = project_points(X_handle.position, K, X_cam)[0]
    return {"corners": px.tolist(), "handle": handle.tolist(), "handle_world": X_handle.position}
