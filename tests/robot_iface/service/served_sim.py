"""A served simulated robot in this process: ``Service`` (memory map, zenoh on a loopback
port) + ``attach_sim`` (the robot in its own thread) + a ``ZenohClient`` with a task token.

The tests reach the raw ``SimRobot`` only through step hooks, which run in the robot's own
thread (``ServedSim.in_robot``): to trigger a cancel or a fault at a chosen instant.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from knowledge import SemanticMap
from robot_iface.service import ServeOptions, Service, ZenohClient, load_config
from robot_iface.service._sim import attach_sim
from tests.robot_iface.service.helpers import TOKEN, free_port, write_config


class ServedSim:
    """``artimap serve --sim KITCHEN --robot-id ROBOT`` in-process, with a client."""

    def __init__(self, tmp: Path, *, kitchen: str = "kitchen1", robot_id: str = "r1") -> None:
        self.robot_id = robot_id
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.map = SemanticMap.open("memory:")
        self.map.init()
        options = ServeOptions(
            map="memory:",
            zenoh_listen=(self.endpoint,),
            robot_id=robot_id,
            config=load_config(write_config(tmp / "serve.toml")),
        )
        self.service = Service(options, smap=self.map)
        try:
            self.robot = attach_sim(self.service, kitchen, robot_id=robot_id)
            self.executor: Any = self.robot.executor
            self.client = ZenohClient([self.endpoint], token=TOKEN, timeout_s=30)
        except BaseException:
            self.service.close()
            raise

    def in_robot(self, fn: Callable[[Any], Any]) -> Any:
        """``fn(raw SimRobot)`` in the robot's thread (no physics runs meanwhile)."""
        return self.robot.run(fn)

    def close(self) -> None:
        self.client.close()
        self.service.close()
        self.robot.close()
        self.map.close()
