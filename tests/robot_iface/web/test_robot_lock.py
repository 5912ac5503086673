"""One driver at a time: the operator page and the zenoh task queue share the robot's
``task_lock`` (``RobotThread.task_lock``)."""

from __future__ import annotations

import threading
from types import SimpleNamespace
from typing import Any

import pytest

from knowledge import SemanticMap
from robot_iface.service import ServiceConfig, ServiceError
from robot_iface.service._sim import SimTaskExecutor
from robot_iface.service._web import OperatorWeb, TaskView


class LockedRobot(SimpleNamespace):
    robot_id = "r"

    def __init__(self) -> None:
        super().__init__(task_lock=threading.Lock())

    def arm_state(self) -> Any:
        return SimpleNamespace(positions=[0.0] * 7)


def test_the_page_refuses_while_another_client_drives_and_releases_after_its_task() -> None:
    robot = LockedRobot()
    with SemanticMap.open("memory:") as smap:
        web = OperatorWeb(smap, robot, ServiceConfig())
        ran = threading.Event()

        def work(_robot: Any, view: TaskView) -> None:
            assert robot.task_lock.locked()  # held while the page's task runs
            view.state = "succeeded"
            ran.set()

        with robot.task_lock:  # a zenoh task is running
            with pytest.raises(ServiceError) as err:
                web._start({"request_id": "a"}, TaskView("t1", "open", None), work)
            assert err.value.code == "busy" and "another client" in str(err.value)
        assert not ran.is_set()
        # the refused request id was not remembered: the same request now starts
        out = web._start({"request_id": "a"}, TaskView("t2", "open", None), work)
        assert out["accepted"] == "t2" and out["duplicate"] is False
        assert ran.wait(10)
        assert web._thread is not None
        web._thread.join(10)
        assert not robot.task_lock.locked()


def test_a_zenoh_task_waits_for_the_page_task_to_release_the_robot() -> None:
    robot = LockedRobot()
    with SemanticMap.open("memory:") as smap:
        ex = SimTaskExecutor(smap, robot)
        seen: list[bool] = []

        def execute(*_args: Any) -> str:
            seen.append(robot.task_lock.locked())
            return "done"

        ex._execute = execute  # type: ignore[method-assign,assignment]
        robot.task_lock.acquire()  # the page's task
        t = threading.Thread(target=lambda: seen.append(ex(None, "iri", None) == "done"))  # type: ignore[arg-type,func-returns-value]
        t.start()
        t.join(0.3)
        assert t.is_alive() and seen == []  # waiting for the robot
        robot.task_lock.release()
        t.join(10)
        assert seen == [True, True]
        assert not robot.task_lock.locked()
