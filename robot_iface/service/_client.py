"""A small client of the zenoh service (used by the CLI, the tests and the benchmark)."""

from __future__ import annotations

import contextlib
import json
import queue
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import zenoh

from articulation.errors import InvalidInputError, RobotLinkError
from robot_iface.service._sparql import ServiceError
from robot_iface.service._zenoh import bearer, zenoh_config

__all__ = ["ZenohClient"]

_FINAL = frozenset({"succeeded", "failed", "cancelled"})


class ZenohClient:
    """Talk to an ``artimap serve`` over zenoh; a context manager.

    Parameters
    ----------
    connect : endpoints to connect to, e.g. ``["tcp/127.0.0.1:7447"]``.
    token : bearer token for updates and tasks (from the service config), if any.
    mode : ``"client"`` (default) or ``"peer"``.
    config_file : a zenoh config (e.g. with ``transport/auth/usrpwd`` credentials).
    prefix : the service's key prefix.
    timeout_s : how long a request waits for its reply.
    """

    def __init__(
        self,
        connect: Sequence[str],
        *,
        token: str | None = None,
        mode: str = "client",
        config_file: Path | None = None,
        prefix: str = "artimap",
        timeout_s: float = 30.0,
    ) -> None:
        cfg = zenoh_config(mode=mode, connect=connect, config_file=config_file)
        try:
            self.session = zenoh.open(cfg)
        except zenoh.ZError as exc:
            raise RobotLinkError(
                f"cannot reach a zenoh service at {', '.join(connect) or '(no endpoint)'}: {exc}"
            ) from exc
        self.prefix = prefix
        self.token = token
        self.timeout_s = timeout_s

    def __enter__(self) -> ZenohClient:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        self.session.close()  # type: ignore[no-untyped-call]

    # raw request ----------------------------------------------------------------------------
    def request(
        self,
        key: str,
        payload: str | bytes = b"",
        *,
        auth: bool = False,
        timeout_s: float | None = None,
    ) -> list[tuple[str, str, bytes]]:
        """All replies of a query on ``key``: (key, encoding, payload) of each.

        Raises
        ------
        ServiceError
            The service answered with an error (its ``code`` and ``message``).
        RobotLinkError
            No reply (no service reachable on ``key``, or zenoh's access control dropped
            the request because this session may not reach it).
        """
        attachment = bearer(self.token) if auth and self.token else None
        replies = self.session.get(
            key,
            payload=payload,
            attachment=attachment,
            timeout=self.timeout_s if timeout_s is None else timeout_s,
        )
        out: list[tuple[str, str, bytes]] = []
        for reply in replies:
            if reply.ok is not None:
                s = reply.ok
                out.append((str(s.key_expr), str(s.encoding), s.payload.to_bytes()))
            elif reply.err is not None:
                raw = reply.err.payload.to_bytes()
                try:
                    data = json.loads(raw)
                    code, message = str(data["error"]), str(data["message"])
                except (ValueError, KeyError, TypeError):
                    code, message = "error", raw.decode("utf-8", "replace")
                raise ServiceError(code, message)
        if not out:
            raise RobotLinkError(
                f"no reply on {key!r}: no artimap service is reachable there, or zenoh's "
                "access control does not let this session reach it"
            )
        return out

    # the map --------------------------------------------------------------------------------
    def sparql(self, query: str, *, format: str | None = None) -> tuple[str, bytes]:
        """Run a SPARQL query; (media type, body) of the answer."""
        key = f"{self.prefix}/kb/sparql" + (f"?format={format}" if format else "")
        _, enc, body = self.request(key, query)[0]
        return enc, body

    def select(self, query: str) -> dict[str, Any]:
        """A SELECT or ASK as decoded SPARQL 1.1 Query Results JSON."""
        enc, body = self.sparql(query)
        if "json" not in enc:
            raise InvalidInputError(f"expected a SELECT or ASK query (the answer is {enc})")
        data: dict[str, Any] = json.loads(body)
        return data

    def update(self, update: str) -> None:
        """Run a SPARQL Update (needs a token with the ``update`` scope, or zenoh ACL)."""
        self.request(f"{self.prefix}/kb/update", update, auth=True)

    # tasks ----------------------------------------------------------------------------------
    def task(self, robot: str, request: dict[str, Any]) -> dict[str, Any]:
        """Submit a task; the acceptance reply ``{"task", "status", "key", ...}``."""
        _, _, body = self.request(
            f"{self.prefix}/robot/{robot}/task", json.dumps(request), auth=True
        )[0]
        data: dict[str, Any] = json.loads(body)
        return data

    def cancel(self, robot: str, task: str) -> dict[str, Any]:
        """Cancel a task; its status after the cancel request."""
        return self.task(robot, {"action": "cancel", "task": task})

    def status(self, robot: str, task: str) -> dict[str, Any]:
        """The latest status of a task."""
        _, _, body = self.request(f"{self.prefix}/robot/{robot}/tasks/{task}")[0]
        data: dict[str, Any] = json.loads(body)
        return data

    def wait(
        self,
        robot: str,
        task: str,
        *,
        timeout_s: float = 600.0,
        on_status: Callable[[dict[str, Any]], None] | None = None,
    ) -> dict[str, Any]:
        """Follow a task's published statuses until it is final; return the final status.

        Subscribes first and then asks for the latest status, so no change is missed.
        """
        updates: queue.Queue[dict[str, Any]] = queue.Queue()

        def on_sample(sample: zenoh.Sample) -> None:
            with contextlib.suppress(ValueError):
                updates.put(json.loads(sample.payload.to_bytes()))

        sub = self.session.declare_subscriber(
            f"{self.prefix}/robot/{robot}/tasks/{task}", on_sample
        )
        deadline = time.monotonic() + timeout_s

        def ask() -> dict[str, Any] | None:
            # while the link is down no reply comes: keep asking until the deadline
            try:
                return self.status(robot, task)
            except RobotLinkError:
                if time.monotonic() >= deadline:
                    raise
                return None

        try:
            first = ask()
            latest: dict[str, Any] = first if first is not None else {"seq": 0}
            seen = int(latest.get("seq", 0))
            if on_status is not None and first is not None:
                on_status(latest)
            while latest.get("status") not in _FINAL:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise RobotLinkError(f"task {task} not finished after {timeout_s:g} s")
                try:
                    st: dict[str, Any] | None = updates.get(timeout=min(left, 1.0))
                except queue.Empty:
                    # a lost publication (link drop) is healed by asking again
                    st = ask()
                if st is None or int(st.get("seq", 0)) <= seen:
                    continue
                seen = int(st["seq"])
                latest = st
                if on_status is not None:
                    on_status(st)
            return latest
        finally:
            sub.undeclare()  # type: ignore[no-untyped-call]
