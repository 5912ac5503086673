"""``artimap serve`` as a library object: map + SPARQL engine + HTTP + zenoh + robot.

While a ``Service`` holds an embedded store it writes ``artimap-service.json`` into the store
directory, naming its HTTP and zenoh endpoints, so other processes (``artimap query``, the
clients) can use the running service instead of meeting the store's lock; see
``find_service``.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from articulation.errors import InvalidInputError, RobotLinkError
from knowledge import SemanticMap
from robot_iface.service._config import ServiceConfig
from robot_iface.service._events import watch_map
from robot_iface.service._http import SparqlHttpServer, parse_host_port
from robot_iface.service._query_process import QueryProcess
from robot_iface.service._sparql import SparqlEngine
from robot_iface.service._tasks import TaskExecutor, TaskQueue
from robot_iface.service._zenoh import ZenohService, zenoh_config

__all__ = [
    "SERVICE_FILE",
    "LockedRobot",
    "RobotThread",
    "ServeOptions",
    "Service",
    "find_service",
    "robot_state",
]

#: Name of the file a running service writes into the embedded store's directory.
SERVICE_FILE = "artimap-service.json"


@dataclass(frozen=True, slots=True, eq=False)
class ServeOptions:
    """What ``artimap serve`` was asked to do (see the CLI for each option)."""

    map: str = "./artimap-data"
    zenoh_listen: tuple[str, ...] = ()
    zenoh_connect: tuple[str, ...] = ()
    zenoh_mode: str = "peer"
    zenoh: bool = True
    multicast: bool = False
    http: str | None = None
    robot_id: str = "sim_robot"
    config: ServiceConfig = field(default_factory=ServiceConfig)
    serve_map: bool = True
    query_process: bool = False


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def find_service(store: str) -> dict[str, Any] | None:
    """The running service holding the embedded store ``store``, if any.

    Returns the service file's content (``{"pid", "http", "zenoh", "prefix", "started"}``)
    when a live process wrote it; ``None`` otherwise (no file, or its writer is gone).
    """
    path = Path(store) / SERVICE_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("pid"), int):
        return None
    if not _pid_alive(int(data["pid"])):
        return None
    return data


class LockedRobot:
    """A robot whose every call holds one lock, so the state publisher can read it while a
    task drives it (PyBullet clients are not thread-safe).

    Attributes that are not callables (e.g. ``world``) are returned as they are.
    """

    def __init__(self, robot: Any, lock: threading.RLock | None = None) -> None:
        object.__setattr__(self, "_robot", robot)
        object.__setattr__(self, "lock", lock or threading.RLock())

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._robot, name)
        if not callable(value):
            return value
        lock = self.lock

        def call(*args: Any, **kwargs: Any) -> Any:
            with lock:
                return value(*args, **kwargs)

        return call


def _pose_json(pose: Any) -> dict[str, list[float]]:
    return {
        "position": [float(v) for v in pose.position],
        "quaternion": [float(v) for v in pose.quaternion],
    }


class RobotThread:
    """A robot that lives in one thread of its own; calls from any thread run there.

    PyBullet clients (and the EGL renderer's context) belong to the thread that made them,
    so the simulated robot is created, used and closed in this thread: a task's calls and
    the state publisher's reads are queued to it one at a time (properties too). Use as a
    context manager or call ``close``.

    Parameters
    ----------
    factory : builds the robot (called in the robot's thread).
    """

    def __init__(self, factory: Callable[[], Any]) -> None:
        #: held by whoever drives the robot through a task (the zenoh task queue, the
        #: operator page), so two clients never move one robot at once
        self.task_lock = threading.Lock()
        #: the task executor serving this robot, if any (``attach_sim`` sets it)
        self.executor: Any = None
        self._jobs: queue.Queue[tuple[Callable[[], Any], Future[Any]] | None] = queue.Queue()
        self._ready: Future[Any] = Future()
        self._thread = threading.Thread(
            target=self._run, args=(factory,), name="robot", daemon=True
        )
        self._thread.start()
        self._robot = self._ready.result()

    def _run(self, factory: Callable[[], Any]) -> None:
        try:
            robot = factory()
        except BaseException as exc:
            self._ready.set_exception(exc)
            return
        self._ready.set_result(robot)
        try:
            while True:
                job = self._jobs.get()
                if job is None:
                    return
                fn, fut = job
                if not fut.set_running_or_notify_cancel():
                    continue
                try:
                    fut.set_result(fn())
                except BaseException as exc:
                    fut.set_exception(exc)
        finally:
            with contextlib.suppress(Exception):
                robot.close()

    def run(self, fn: Callable[[Any], Any]) -> Any:
        """``fn(robot)`` in the robot's thread; its result (or exception)."""
        if threading.current_thread() is self._thread:
            return fn(self._robot)
        fut: Future[Any] = Future()
        if not self._thread.is_alive():
            raise RobotLinkError("the robot's thread has stopped")
        self._jobs.put((lambda: fn(self._robot), fut))
        return fut.result()

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        value = self.run(lambda robot: getattr(robot, name))
        if not callable(value):
            return value

        def call(*args: Any, **kwargs: Any) -> Any:
            return self.run(lambda _robot: value(*args, **kwargs))

        return call

    def close(self) -> None:
        """Close the robot (in its thread) and end the thread."""
        if self._thread.is_alive():
            self._jobs.put(None)
            self._thread.join(timeout=30)

    def __enter__(self) -> RobotThread:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def robot_state(robot: Any) -> dict[str, Any]:
    """Base pose, arm joints and gripper of a ``Robot`` as a JSON-ready dict (SI units).

    The gripper pose is given in the base frame (``X_base_gripper``, what forward
    kinematics gives) and in the world frame (``X_world_gripper``).
    """
    names = robot.arm_joint_names  # a property of the Robot protocol
    base = robot.base_pose()
    arm = robot.arm_state()
    X_base_gripper = robot.forward_kinematics()
    X_world_gripper = base.as_pose() @ X_base_gripper
    return {
        "time_robot": float(robot.now()),
        "base": {"x": float(base.x), "y": float(base.y), "yaw": float(base.yaw)},
        "torso": float(robot.torso_height()),
        "arm": {
            "names": list(names() if callable(names) else names),
            "position": [float(v) for v in arm.positions],
            "velocity": [float(v) for v in arm.velocities],
        },
        "gripper": {
            "width": float(robot.gripper_width()),
            "X_base_gripper": _pose_json(X_base_gripper),
            "X_world_gripper": _pose_json(X_world_gripper),
        },
    }


class Service:
    """A running artimap service; a context manager.

    Parameters
    ----------
    options : what to serve (map, endpoints, config).
    smap : an already opened map (tests); else the map is opened from ``options.map``.
    """

    def __init__(self, options: ServeOptions, *, smap: SemanticMap | None = None) -> None:
        self.options = options
        self._own_map = smap is None
        self.map = (
            smap if smap is not None else SemanticMap.open(options.map, agent="artimap-serve")
        )
        self.http: SparqlHttpServer | None = None
        self.zenoh: ZenohService | None = None
        self._service_file: Path | None = None
        self._listeners: list[Callable[[list[dict[str, Any]]], None]] = []
        try:
            self.query_process: QueryProcess | None = None
            if options.query_process and options.serve_map and self.map.oxigraph_store is not None:
                self.query_process = QueryProcess(self.map, options.config.limits)
            self.engine = SparqlEngine(
                self.map, limits=options.config.limits, query_process=self.query_process
            )
            watch_map(self.map, self._on_events)
            if options.http:
                host, port = parse_host_port(options.http)
                self.http = SparqlHttpServer(
                    self.engine, options.config, host=host, port=port
                ).start()
            if options.zenoh:
                cfg = zenoh_config(
                    mode=options.zenoh_mode,
                    listen=options.zenoh_listen,
                    connect=options.zenoh_connect,
                    config_file=options.config.zenoh_config_file,
                    multicast=options.multicast,
                )
                self.zenoh = ZenohService(
                    cfg, self.engine, options.config, serve_map=options.serve_map
                )
            self._write_service_file()
        except BaseException:
            self.close()
            raise

    def add_listener(self, listener: Callable[[list[dict[str, Any]]], None]) -> None:
        """Also call ``listener`` with the events of every map change."""
        self._listeners.append(listener)

    def _on_events(self, events: list[dict[str, Any]]) -> None:
        if self.zenoh is not None:
            self.zenoh.publish_events(events)
        for listener in self._listeners:
            with contextlib.suppress(Exception):
                listener(events)

    def add_robot(
        self,
        robot_id: str,
        *,
        executor: TaskExecutor | None = None,
        state: Callable[[], dict[str, Any]] | None = None,
    ) -> TaskQueue | None:
        """Serve a robot's tasks and state over zenoh (needs zenoh)."""
        if self.zenoh is None:
            raise InvalidInputError("robots are served over zenoh; it is disabled")
        return self.zenoh.add_robot(robot_id, executor=executor, state=state)

    @property
    def endpoints(self) -> dict[str, Any]:
        """Where the service listens: ``{"http": URL or None, "zenoh": [endpoints]}``."""
        return {
            "http": None if self.http is None else self.http.url,
            "zenoh": list(self.options.zenoh_listen) if self.zenoh is not None else [],
            "prefix": self.options.config.prefix,
        }

    def _write_service_file(self) -> None:
        store = self.map.store
        if store == "memory:" or store.startswith("sparql+"):
            return
        path = Path(store) / SERVICE_FILE
        data = {"pid": os.getpid(), "started": time.time(), **self.endpoints}
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(data), encoding="utf-8")
        tmp.replace(path)
        self._service_file = path

    def close(self) -> None:
        """Stop everything and release the map."""
        if self.zenoh is not None:
            self.zenoh.close()
            self.zenoh = None
        if self.http is not None:
            self.http.stop()
            self.http = None
        engine = getattr(self, "engine", None)
        if engine is not None:
            engine.close()
        process = getattr(self, "query_process", None)
        if process is not None:
            process.close()
            self.query_process = None
        if self._service_file is not None:
            with contextlib.suppress(OSError):
                self._service_file.unlink()
            self._service_file = None
        if self._own_map:
            self.map.close()
            self._own_map = False

    def __enter__(self) -> Service:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
