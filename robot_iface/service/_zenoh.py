"""The zenoh face of the service: SPARQL, updates, events, robot tasks and state.

Key expressions (``P`` is the configured prefix, ``artimap`` by default):

- ``P/kb/sparql`` queryable: payload a SPARQL query (UTF-8); reply SPARQL 1.1 Query Results
  JSON (Turtle for CONSTRUCT/DESCRIBE; selector parameter ``format=json|xml|csv|tsv|turtle|
  ntriples`` to choose). Updates are refused.
- ``P/kb/update`` queryable: payload a SPARQL Update; authorised requests only.
- ``P/kb/events`` publications: JSON events on every committed map change.
- ``P/robot/{id}/task`` queryable: JSON task requests (see ``parse_task_request``); replies
  ``{"task": ID, "status": "accepted", "key": ...}`` at once; authorised requests only.
- ``P/robot/{id}/tasks/{task}``: every status change is published there; a query on it
  (or on ``P/robot/{id}/tasks/*``) returns the latest status.
- ``P/robot/{id}/state`` publications: base pose, arm joints, gripper at 10 Hz.

Errors are replies whose payload is ``{"error": CODE, "message": ...}`` (``reply_err``,
encoding ``application/json``). A request is authorised by a bearer token in the query's
attachment (``Bearer TOKEN``) naming a credential with the needed scope, or, when the
service config sets ``zenoh.trust_acl = true``, by zenoh itself (authentication plus an
access-control list in the zenoh config that lets only some users reach those keys).
"""

from __future__ import annotations

import contextlib
import functools
import json
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import TracebackType
from typing import Any

import zenoh

from articulation.errors import InvalidInputError, RobotLinkError
from robot_iface.service._config import ServiceConfig
from robot_iface.service._sparql import ServiceError, SparqlEngine
from robot_iface.service._tasks import TaskExecutor, TaskQueue, TaskStatus, parse_task_request

__all__ = ["ZenohService", "bearer", "zenoh_config"]

_FORMATS = {
    "json": "application/sparql-results+json",
    "xml": "application/sparql-results+xml",
    "csv": "text/csv",
    "tsv": "text/tab-separated-values",
    "turtle": "text/turtle",
    "ntriples": "application/n-triples",
}
_MODES = ("peer", "router", "client")


def zenoh_config(
    *,
    mode: str = "peer",
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    config_file: Path | None = None,
    multicast: bool = False,
) -> zenoh.Config:
    """A zenoh configuration: a file (optional) with mode, endpoints and scouting on top.

    Multicast scouting is off unless ``multicast``: peers find each other through the
    listen/connect endpoints only.

    Raises
    ------
    InvalidInputError
        Unknown mode, a malformed endpoint, or an unreadable/invalid config file.
    """
    if mode not in _MODES:
        raise InvalidInputError(f"zenoh mode must be one of {', '.join(_MODES)} (got {mode!r})")
    for ep in (*listen, *connect):
        proto, sep, addr = ep.partition("/")
        if not sep or not proto or not addr:
            raise InvalidInputError(f"a zenoh endpoint looks like tcp/127.0.0.1:7447 (got {ep!r})")
    try:
        cfg = zenoh.Config.from_file(str(config_file)) if config_file else zenoh.Config()
        cfg.insert_json5("mode", json.dumps(mode))
        cfg.insert_json5("scouting/multicast/enabled", "true" if multicast else "false")
        if listen:
            cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
        if connect:
            cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    except zenoh.ZError as exc:
        raise InvalidInputError(f"invalid zenoh configuration: {exc}") from exc
    return cfg


def bearer(token: str) -> str:
    """The attachment that authorises a request: ``"Bearer TOKEN"``."""
    return f"Bearer {token}"


def _token(query: zenoh.Query) -> str | None:
    att = query.attachment
    if att is None:
        return None
    try:
        text = att.to_string().strip()
    except Exception:
        return None
    scheme, _, token = text.partition(" ")
    if scheme.lower() == "bearer" and token.strip():
        return token.strip()
    return None


def _payload_text(query: zenoh.Query, limit: int) -> str:
    payload = query.payload
    if payload is None:
        return ""
    raw = payload.to_bytes()
    if len(raw) > limit:
        raise ServiceError(
            "bad_request", f"a request must be at most {limit} bytes (got {len(raw)})", status=413
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ServiceError("bad_request", "the payload must be UTF-8 text") from None


class _Robot:
    def __init__(self, robot_id: str) -> None:
        self.robot_id = robot_id
        self.tasks: TaskQueue | None = None
        self.state_pub: Any = None
        self.state_fn: Callable[[], dict[str, Any]] | None = None


class ZenohService:
    """The zenoh service of one ``artimap serve`` process; a context manager.

    Parameters
    ----------
    session_config : from ``zenoh_config``.
    engine : the SPARQL engine (the map).
    config : credentials, key prefix, ``trust_acl``.
    workers : threads that answer queries (a slow query never blocks zenoh's own threads).
    serve_map : answer ``P/kb/sparql`` and ``P/kb/update``. Off for robot processes that
        share a map served by another process: every answerer of ``P/kb/update`` would
        apply an update, so one shared map needs exactly one.
    """

    def __init__(
        self,
        session_config: zenoh.Config,
        engine: SparqlEngine,
        config: ServiceConfig,
        *,
        workers: int = 8,
        serve_map: bool = True,
    ) -> None:
        self.engine = engine
        self.config = config
        self.prefix = config.prefix
        try:
            self.session = zenoh.open(session_config)
        except zenoh.ZError as exc:
            raise RobotLinkError(f"cannot open the zenoh session: {exc}") from exc
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="zenoh-req")
        self._decl: list[Any] = []
        self._robots: dict[str, _Robot] = {}
        self._stop = threading.Event()
        self._state_thread: threading.Thread | None = None
        self._closed = False
        self.requests_served = 0
        p = self.prefix
        self._events = self.session.declare_publisher(f"{p}/kb/events")
        self._decl.append(self._events)
        if serve_map:
            self._decl.append(
                self.session.declare_queryable(f"{p}/kb/sparql", self._dispatch(self._on_sparql))
            )
            self._decl.append(
                self.session.declare_queryable(f"{p}/kb/update", self._dispatch(self._on_update))
            )

    # lifecycle ------------------------------------------------------------------------------
    def __enter__(self) -> ZenohService:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Stop the tasks and the state publisher, undeclare everything, close the session."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._state_thread is not None:
            self._state_thread.join(timeout=2)
        for robot in self._robots.values():
            if robot.tasks is not None:
                robot.tasks.close()
        self._pool.shutdown(wait=True, cancel_futures=True)
        for d in reversed(self._decl):
            with contextlib.suppress(Exception):
                d.undeclare()
        self.session.close()  # type: ignore[no-untyped-call]

    # robots ---------------------------------------------------------------------------------
    def add_robot(
        self,
        robot_id: str,
        *,
        executor: TaskExecutor | None = None,
        state: Callable[[], dict[str, Any]] | None = None,
    ) -> TaskQueue | None:
        """Serve tasks (``executor``) and state (``state``, polled at 10 Hz) of one robot.

        Returns the robot's task queue (``None`` without an executor).
        """
        if not robot_id or any(c in robot_id for c in "/*$#? "):
            raise InvalidInputError(
                f"a robot id must be a non-empty key chunk without '/', '*', '$', '#', '?' or spaces (got {robot_id!r})"
            )
        if robot_id in self._robots:
            raise InvalidInputError(f"robot {robot_id!r} is already served")
        robot = _Robot(robot_id)
        base = f"{self.prefix}/robot/{robot_id}"
        if executor is not None:
            robot.tasks = TaskQueue(robot_id, executor, publish=self._publish_status)
            self._decl.append(
                self.session.declare_queryable(
                    f"{base}/task", self._dispatch(functools.partial(self._on_task, robot=robot))
                )
            )
            self._decl.append(
                self.session.declare_queryable(
                    f"{base}/tasks/*",
                    self._dispatch(functools.partial(self._on_status, robot=robot)),
                )
            )
        if state is not None:
            robot.state_fn = state
            robot.state_pub = self.session.declare_publisher(f"{base}/state")
            self._decl.append(robot.state_pub)
        self._robots[robot_id] = robot
        if state is not None and self._state_thread is None:
            self._state_thread = threading.Thread(
                target=self._state_loop, name="robot-state", daemon=True
            )
            self._state_thread.start()
        return robot.tasks

    def _state_loop(self, period_s: float = 0.1) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            for robot in list(self._robots.values()):
                if robot.state_fn is None:
                    continue
                try:
                    msg = robot.state_fn()
                    msg.setdefault("robot", robot.robot_id)
                    msg.setdefault("time", time.time())
                    robot.state_pub.put(json.dumps(msg), encoding="application/json")
                except Exception:  # a failing state read skips one sample, never the loop
                    pass
            next_t += period_s
            delay = next_t - time.monotonic()
            if delay < 0:
                next_t = time.monotonic()
                delay = 0
            self._stop.wait(delay)

    # events ---------------------------------------------------------------------------------
    def publish_events(self, events: Sequence[dict[str, Any]]) -> None:
        """Publish map-change events on ``P/kb/events`` (one sample each)."""
        if self._closed:
            return
        for ev in events:
            with contextlib.suppress(Exception):
                self._events.put(json.dumps(ev), encoding="application/json")

    def _publish_status(self, status: TaskStatus) -> None:
        if self._closed:
            return
        key = f"{self.prefix}/robot/{status.robot}/tasks/{status.task}"
        with contextlib.suppress(Exception):
            self.session.put(key, json.dumps(status.as_json()), encoding="application/json")

    # request handling -----------------------------------------------------------------------
    def _dispatch(self, handler: Callable[[zenoh.Query], None]) -> Callable[[zenoh.Query], None]:
        def on_query(query: zenoh.Query) -> None:
            try:
                self._pool.submit(self._guarded, handler, query)
            except RuntimeError:  # shutting down
                self._reply_error(
                    query, ServiceError("internal", "the service is shutting down", status=503)
                )
                query.drop()  # type: ignore[no-untyped-call]

        return on_query

    def _guarded(self, handler: Callable[[zenoh.Query], None], query: zenoh.Query) -> None:
        try:
            handler(query)
        except ServiceError as err:
            self._reply_error(query, err)
        except Exception as exc:  # never let a request take the service down
            self._reply_error(
                query,
                ServiceError(
                    "internal", f"internal error: {type(exc).__name__}: {exc}", status=500
                ),
            )
        finally:
            self.requests_served += 1
            with contextlib.suppress(Exception):
                query.drop()  # type: ignore[no-untyped-call]

    @staticmethod
    def _reply_json(query: zenoh.Query, data: Any, key: str | None = None) -> None:
        query.reply(key or query.key_expr, json.dumps(data), encoding="application/json")

    @staticmethod
    def _reply_error(query: zenoh.Query, err: ServiceError) -> None:
        with contextlib.suppress(Exception):
            query.reply_err(json.dumps(err.as_json()), encoding="application/json")

    def _authorise(self, query: zenoh.Query, scope: str) -> None:
        if self.config.trust_acl:
            return  # zenoh authentication + ACL decided who may reach this key
        token = _token(query)
        if token is None:
            raise ServiceError(
                "unauthorised",
                f"this request needs a credential with the {scope!r} scope: attach 'Bearer TOKEN'",
                status=401,
            )
        if self.config.authorise(token, scope) is None:
            raise ServiceError(
                "forbidden", f"this credential lacks the {scope!r} scope", status=403
            )

    def _on_sparql(self, query: zenoh.Query) -> None:
        text = _payload_text(query, self.engine.limits.max_request_bytes)
        if not text.strip():
            raise ServiceError(
                "bad_request", "the payload must be a SPARQL query (UTF-8); it was empty"
            )
        fmt = query.parameters.get("format")
        accept = None
        if fmt is not None:
            if fmt not in _FORMATS:
                raise ServiceError(
                    "not_acceptable",
                    f"format must be one of {', '.join(_FORMATS)} (got {fmt!r})",
                    status=406,
                )
            accept = _FORMATS[fmt]
        reply = self.engine.query(text, accept=accept)
        query.reply(query.key_expr, reply.body, encoding=reply.content_type)

    def _on_update(self, query: zenoh.Query) -> None:
        self._authorise(query, "update")
        text = _payload_text(query, self.engine.limits.max_request_bytes)
        if not text.strip():
            raise ServiceError(
                "bad_request", "the payload must be a SPARQL Update (UTF-8); it was empty"
            )
        self.engine.update(text)
        self._reply_json(query, {"status": "ok"})

    def _on_task(self, query: zenoh.Query, robot: _Robot) -> None:
        self._authorise(query, "task")
        text = _payload_text(query, 65536)
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ServiceError(
                "invalid_json", f"the task request is not valid JSON: {exc}"
            ) from None
        req = parse_task_request(data)
        tasks = robot.tasks
        if tasks is None:  # pragma: no cover - queryable exists only with a queue
            raise ServiceError("internal", "this robot takes no tasks", status=500)
        if isinstance(req, str):
            status = tasks.cancel(req)
            self._reply_json(query, status.as_json())
            return
        status = tasks.submit(req)
        key = f"{self.prefix}/robot/{robot.robot_id}/tasks/{status.task}"
        self._reply_json(
            query,
            {
                "task": status.task,
                "status": "accepted",
                "key": key,
                "object": status.object,
                "position": status.position,
            },
        )

    def _on_status(self, query: zenoh.Query, robot: _Robot) -> None:
        tasks = robot.tasks
        if tasks is None:  # pragma: no cover
            raise ServiceError("internal", "this robot takes no tasks", status=500)
        asked = zenoh.KeyExpr(str(query.key_expr))
        base = f"{self.prefix}/robot/{robot.robot_id}/tasks"
        found = False
        for status in tasks.statuses():
            key = zenoh.KeyExpr(f"{base}/{status.task}")
            if asked.intersects(key):
                self._reply_json(query, status.as_json(), key=str(key))
                found = True
        if not found:
            raise ServiceError(
                "unknown_task",
                f"no task matches {str(asked)!r} on robot {robot.robot_id!r}",
                status=404,
            )
