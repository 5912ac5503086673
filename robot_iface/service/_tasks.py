"""Robot tasks as a service: validated JSON requests, one queue per robot, progress, cancel.

A request is ``{"action": "open"|"close"|"explore", "object": IRI}`` or with ``"point":
[x, y, z]`` (metres, map frame: the object nearest that point) instead of ``"object"``, and
an optional ``"to"`` (fraction of the range, 0..1, for ``open``). ``{"action": "cancel",
"task": ID}`` cancels a queued or running task. Tasks of one robot run one at a time in the
order they were accepted; each has a status that is published on every change.
"""

from __future__ import annotations

import itertools
import math
import queue
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol

from robot_iface.service._sparql import ServiceError

__all__ = [
    "TASK_ACTIONS",
    "TaskContext",
    "TaskExecutor",
    "TaskOutcome",
    "TaskQueue",
    "TaskRequest",
    "TaskStatus",
    "parse_task_request",
]

#: Actions a task request may name.
TASK_ACTIONS = ("open", "close", "explore")

State = Literal["accepted", "running", "succeeded", "failed", "cancelled"]
FINAL_STATES = frozenset({"succeeded", "failed", "cancelled"})

_IRI_BAD = frozenset('<>"{}|^`\\ \t\r\n')


@dataclass(frozen=True, slots=True, eq=False)
class TaskRequest:
    """A validated task request.

    Attributes
    ----------
    action : ``"open"``, ``"close"`` or ``"explore"``.
    object : IRI of the object, or ``None`` when ``point`` designates it.
    point : (x, y, z), metres, map frame: the object nearest this point is meant.
    to : for ``open``: the opening as a fraction of the configuration range, 0..1.
    """

    action: str
    object: str | None = None
    point: tuple[float, float, float] | None = None
    to: float | None = None

    def as_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"action": self.action}
        if self.object is not None:
            out["object"] = self.object
        if self.point is not None:
            out["point"] = list(self.point)
        if self.to is not None:
            out["to"] = self.to
        return out


def _bad(message: str, code: str = "bad_request") -> ServiceError:
    return ServiceError(code, message, status=400)


def parse_task_request(data: Any) -> TaskRequest | str:
    """A ``TaskRequest`` from decoded JSON, or the task id of a cancel request.

    Raises
    ------
    ServiceError
        ``bad_request`` (wrong shape or types), ``unknown_action``.
    """
    if not isinstance(data, dict):
        raise _bad(f"a task request must be a JSON object (got {type(data).__name__})")
    action = data.get("action")
    if not isinstance(action, str):
        raise _bad('a task request needs "action": one of "open", "close", "explore", "cancel"')
    if action == "cancel":
        task = data.get("task")
        if not isinstance(task, str) or not task or set(data) - {"action", "task"}:
            raise _bad('a cancel request is {"action": "cancel", "task": ID}')
        return task
    if action not in TASK_ACTIONS:
        raise _bad(
            f"unknown action {action!r}; use one of {', '.join(TASK_ACTIONS)} or cancel",
            "unknown_action",
        )
    unknown = set(data) - {"action", "object", "point", "to"}
    if unknown:
        raise _bad(f"unknown fields {sorted(unknown)} in a task request")
    obj = data.get("object")
    point = data.get("point")
    if (obj is None) == (point is None):
        raise _bad('a task request needs exactly one of "object" (an IRI) and "point" ([x, y, z])')
    if obj is not None and (
        not isinstance(obj, str)
        or ":" not in obj
        or len(obj) > 2000
        or any(c in _IRI_BAD or ord(c) < 0x20 for c in obj)
    ):
        raise _bad(f'"object" must be an absolute IRI (got {obj!r:.200})')
    pt: tuple[float, float, float] | None = None
    if point is not None:
        if (
            not isinstance(point, list)
            or len(point) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in point)
            or not all(math.isfinite(float(v)) for v in point)
        ):
            raise _bad(
                f'"point" must be [x, y, z] with finite numbers, metres (got {point!r:.200})'
            )
        pt = (float(point[0]), float(point[1]), float(point[2]))
    to = data.get("to")
    if to is not None:
        if (
            not isinstance(to, int | float)
            or isinstance(to, bool)
            or not math.isfinite(float(to))
            or not 0.0 <= float(to) <= 1.0
        ):
            raise _bad(
                f'"to" must be a number in [0, 1], a fraction of the range (got {to!r:.100})'
            )
        if action != "open":
            raise _bad(f'"to" applies to "open" only (got it with {action!r})')
        to = float(to)
    return TaskRequest(action, obj, pt, to)


@dataclass(frozen=True, slots=True, eq=False)
class TaskStatus:
    """The status of one task, as published on ``.../robot/{id}/tasks/{task}``."""

    task: str
    robot: str
    request: TaskRequest
    status: State
    seq: int
    created: float
    updated: float
    progress: float | None = None
    message: str | None = None
    object: str | None = None
    failure_mode: str | None = None
    episode: str | None = None
    position: int | None = None  # place in the queue while accepted

    @property
    def final(self) -> bool:
        return self.status in FINAL_STATES

    def as_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "task": self.task,
            "robot": self.robot,
            "status": self.status,
            "seq": self.seq,
            "request": self.request.as_json(),
            "created": self.created,
            "updated": self.updated,
        }
        for name in ("progress", "message", "object", "failure_mode", "episode", "position"):
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        return out


@dataclass(frozen=True, slots=True, eq=False)
class TaskOutcome:
    """What an executor returns: success, the failure mode, the episode written."""

    succeeded: bool
    object: str | None = None
    failure_mode: str | None = None
    episode: str | None = None
    message: str | None = None
    cancelled: bool = False


class TaskContext:
    """Handed to an executor: report progress, check for cancellation."""

    def __init__(self, on_progress: Callable[[float | None, str | None], None]) -> None:
        self._on_progress = on_progress
        self._cancel = threading.Event()

    def progress(self, fraction: float | None = None, message: str | None = None) -> None:
        """Report progress (``fraction`` 0..1 or None) and a short message."""
        if fraction is not None:
            fraction = min(1.0, max(0.0, float(fraction)))
        self._on_progress(fraction, message)

    def cancelled(self) -> bool:
        """Whether the task was asked to stop (the executor should stop safely)."""
        return self._cancel.is_set()

    def cancel(self) -> None:
        self._cancel.set()


class TaskExecutor(Protocol):
    """Runs one task on the robot; called in the robot's worker thread."""

    def resolve(self, request: TaskRequest) -> str:
        """The object IRI a request means; raises ServiceError ``unknown_object``."""
        ...

    def __call__(
        self, request: TaskRequest, object_iri: str, context: TaskContext
    ) -> TaskOutcome: ...


@dataclass(slots=True)
class _Entry:
    status: TaskStatus
    context: TaskContext
    object: str = ""
    done: threading.Event = field(default_factory=threading.Event)


class TaskQueue:
    """The task queue of one robot: a worker thread runs accepted tasks one at a time.

    Parameters
    ----------
    robot_id : the robot's id.
    executor : runs a task (see ``TaskExecutor``).
    publish : called with every new status (progress, final result).
    keep : how many finished tasks stay queryable.
    """

    def __init__(
        self,
        robot_id: str,
        executor: TaskExecutor,
        *,
        publish: Callable[[TaskStatus], None] | None = None,
        keep: int = 200,
    ) -> None:
        self.robot_id = robot_id
        self._executor = executor
        self._publish = publish or (lambda _s: None)
        self._keep = keep
        self._lock = threading.Lock()
        self._tasks: dict[str, _Entry] = {}
        self._order: list[str] = []
        self._pending: queue.Queue[str | None] = queue.Queue()
        self._seq = itertools.count(1)
        self._thread = threading.Thread(target=self._run, name=f"tasks-{robot_id}", daemon=True)
        self._thread.start()

    # requests -------------------------------------------------------------------------------
    def submit(self, request: TaskRequest) -> TaskStatus:
        """Accept a task (after resolving its object) and queue it.

        Raises
        ------
        ServiceError
            ``unknown_object``: the object is not in the map or no object is near the point.
        """
        obj = self._executor.resolve(request)
        now = time.time()
        task_id = uuid.uuid4().hex[:12]
        with self._lock:
            waiting = sum(1 for e in self._tasks.values() if not e.status.final)
            status = TaskStatus(
                task=task_id,
                robot=self.robot_id,
                request=request,
                status="accepted",
                seq=next(self._seq),
                created=now,
                updated=now,
                object=obj,
                position=waiting,
            )
            entry = _Entry(status, TaskContext(lambda f, m: self._progress(task_id, f, m)), obj)
            self._tasks[task_id] = entry
            self._order.append(task_id)
            self._trim()
        self._publish(status)
        self._pending.put(task_id)
        return status

    def cancel(self, task_id: str) -> TaskStatus:
        """Cancel a queued task at once, or ask a running one to stop safely.

        Raises
        ------
        ServiceError
            ``unknown_task``.
        """
        with self._lock:
            entry = self._tasks.get(task_id)
            if entry is None:
                raise ServiceError(
                    "unknown_task", f"no task {task_id!r} on robot {self.robot_id!r}", status=404
                )
            entry.context.cancel()
            if entry.status.status != "accepted":
                return entry.status
            status = self._set(entry, status="cancelled", message="cancelled before it started")
        self._publish(status)
        entry.done.set()
        return status

    def status(self, task_id: str) -> TaskStatus:
        """The latest status of a task (``ServiceError`` ``unknown_task``)."""
        with self._lock:
            entry = self._tasks.get(task_id)
            if entry is None:
                raise ServiceError(
                    "unknown_task", f"no task {task_id!r} on robot {self.robot_id!r}", status=404
                )
            return entry.status

    def statuses(self) -> list[TaskStatus]:
        """Every known task's latest status, oldest first."""
        with self._lock:
            return [self._tasks[t].status for t in self._order]

    def wait(self, task_id: str, timeout_s: float | None = None) -> TaskStatus:
        """Block until the task is final (or the timeout passes); return its status."""
        with self._lock:
            entry = self._tasks.get(task_id)
        if entry is None:
            raise ServiceError("unknown_task", f"no task {task_id!r}", status=404)
        entry.done.wait(timeout_s)
        return self.status(task_id)

    def close(self, timeout_s: float = 5.0) -> None:
        """Cancel what is queued, ask the running task to stop, end the worker."""
        with self._lock:
            ids = [t for t in self._order if not self._tasks[t].status.final]
        for t in ids:
            self.cancel(t)
        self._pending.put(None)
        self._thread.join(timeout_s)

    # worker ---------------------------------------------------------------------------------
    def _set(self, entry: _Entry, **changes: Any) -> TaskStatus:
        entry.status = replace(entry.status, seq=next(self._seq), updated=time.time(), **changes)
        return entry.status

    def _trim(self) -> None:
        finished = [t for t in self._order if self._tasks[t].status.final]
        while len(self._order) > self._keep and finished:
            t = finished.pop(0)
            self._order.remove(t)
            del self._tasks[t]

    def _progress(self, task_id: str, fraction: float | None, message: str | None) -> None:
        with self._lock:
            entry = self._tasks.get(task_id)
            if entry is None or entry.status.final:
                return
            status = self._set(entry, progress=fraction, message=message)
        self._publish(status)

    def _run(self) -> None:
        while True:
            task_id = self._pending.get()
            if task_id is None:
                return
            with self._lock:
                entry = self._tasks.get(task_id)
                if entry is None or entry.status.status != "accepted":
                    continue
                status = self._set(entry, status="running", position=None, progress=0.0)
            self._publish(status)
            try:
                outcome = self._executor(entry.status.request, entry.object, entry.context)
            except ServiceError as exc:
                outcome = TaskOutcome(
                    False, failure_mode=None, message=f"{exc.code}: {exc.message}"
                )
            except Exception as exc:  # a failing task must not take the robot's queue down
                outcome = TaskOutcome(False, message=f"task crashed: {type(exc).__name__}: {exc}")
            final: State
            if outcome.cancelled or (not outcome.succeeded and entry.context.cancelled()):
                final = "cancelled"
            else:
                final = "succeeded" if outcome.succeeded else "failed"
            with self._lock:
                status = self._set(
                    entry,
                    status=final,
                    progress=1.0 if final == "succeeded" else entry.status.progress,
                    failure_mode=outcome.failure_mode,
                    episode=outcome.episode,
                    object=outcome.object or entry.object,
                    message=outcome.message,
                )
            self._publish(status)
            entry.done.set()
