"""The SPARQL engine behind the HTTP endpoint and the zenoh queryables.

One ``SparqlEngine`` serves a ``SemanticMap``: queries run on the store's own engine with a
time limit, a result-size limit and a bound on concurrent evaluations; updates go through
``SemanticMap.sparql_update`` (one SHACL-checked transaction) one at a time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass

from articulation.errors import ArtimapError, InvalidInputError, ShapeViolationError, StoreError
from knowledge import QueryLimitError, SemanticMap
from robot_iface.service._config import Limits
from robot_iface.service._priority import CONTROL_PRIORITY, ControlPriority
from robot_iface.service._query_process import QueryProcess
from robot_iface.service._results import (
    GRAPH_FORMATS,
    RESULT_FORMATS,
    QueryAnswer,
    negotiate,
    serialize_answer,
)

__all__ = ["Reply", "ServiceError", "SparqlEngine", "looks_like_update"]


class ServiceError(ArtimapError):
    """A request the service refuses: a machine-readable ``code``, an HTTP ``status``.

    Codes: ``malformed_query``, ``update_not_allowed``, ``unauthorised``, ``forbidden``,
    ``timeout``, ``too_many_results``, ``busy``, ``not_acceptable``,
    ``unsupported_media_type``, ``shape_violation``, ``bad_request``, ``invalid_json``,
    ``unknown_action``, ``unknown_object``, ``unknown_task``, ``store_error``, ``internal``.
    """

    def __init__(self, code: str, message: str, *, status: int = 400) -> None:
        super().__init__(message)
        self.code = code
        self.status = status
        self.message = message

    def as_json(self) -> dict[str, str]:
        """The error reply body: ``{"error": CODE, "message": ...}``."""
        return {"error": self.code, "message": self.message}


@dataclass(frozen=True, slots=True, eq=False)
class Reply:
    """A serialized answer: its media type and body."""

    content_type: str
    body: bytes


def looks_like_update(text: str) -> bool:
    """Whether ``text`` parses as a SPARQL 1.1 Update (used to explain a refused query)."""
    if len(text) > 200_000:
        return False
    from rdflib.plugins.sparql.parser import parseUpdate

    try:
        parseUpdate(text)
    except Exception:
        return False
    return True


class _CancelledError(Exception):
    pass


class SparqlEngine:
    """Query and update a ``SemanticMap`` within ``limits``; thread-safe.

    Parameters
    ----------
    smap : the map served (held open by the caller).
    limits : time, size and concurrency bounds for queries.
    on_update : called after each committed update with the update text (events).
    priority : control loops of this process that query evaluation steps aside for
        between slices of solutions (default: the process's ``CONTROL_PRIORITY``; None:
        none).
    query_process : a ``QueryProcess``: ``query`` (what the HTTP and zenoh endpoints call)
        is then answered there, out of this process's interpreter lock; ``run`` and
        updates stay here. If the child has stopped, queries are answered here again.
    """

    def __init__(
        self,
        smap: SemanticMap,
        *,
        limits: Limits | None = None,
        on_update: Callable[[str], None] | None = None,
        priority: ControlPriority | None = CONTROL_PRIORITY,
        query_process: QueryProcess | None = None,
    ) -> None:
        self.map = smap
        self.priority = priority
        #: answers ``query`` in a separate process (from a replica of the map), if set
        self.query_process = query_process
        self.limits = limits or Limits()
        self._on_update = on_update
        self._slots = threading.BoundedSemaphore(self.limits.max_concurrent_queries)
        self._pool = ThreadPoolExecutor(
            max_workers=self.limits.max_concurrent_queries, thread_name_prefix="sparql"
        )
        self._update_lock = threading.Lock()
        self.queries_served = 0

    def close(self) -> None:
        """Stop the worker threads (running evaluations are abandoned)."""
        self._pool.shutdown(wait=False, cancel_futures=True)

    # queries --------------------------------------------------------------------------------
    def run(self, text: str) -> QueryAnswer:
        """Evaluate a query within the limits.

        Raises
        ------
        ServiceError
            ``malformed_query``, ``update_not_allowed``, ``timeout``, ``too_many_results``,
            ``busy`` or ``store_error``.
        """
        if len(text.encode("utf-8")) > self.limits.max_request_bytes:
            raise ServiceError(
                "bad_request",
                f"a query must be at most {self.limits.max_request_bytes} bytes "
                f"(got {len(text.encode('utf-8'))})",
                status=413,
            )
        timeout = self.limits.query_timeout_s
        t0 = time.monotonic()
        if not self._slots.acquire(timeout=timeout):
            raise ServiceError(
                "busy",
                f"{self.limits.max_concurrent_queries} queries are running; try again later",
                status=503,
            )
        cancel = threading.Event()
        deadline = t0 + timeout
        try:
            future: Future[QueryAnswer] = self._pool.submit(self._evaluate, text, deadline, cancel)
        except RuntimeError as exc:
            self._slots.release()
            raise ServiceError("internal", "the service is shutting down", status=503) from exc
        future.add_done_callback(lambda _f: self._slots.release())
        try:
            answer = future.result(timeout=max(0.0, deadline - time.monotonic()) + 0.05)
        except FutureTimeout:
            cancel.set()
            raise ServiceError(
                "timeout",
                f"the query ran longer than the limit of {timeout:g} s; narrow it down "
                "(add LIMIT, more specific patterns)",
                status=503,
            ) from None
        except _CancelledError:
            raise ServiceError(
                "timeout", f"the query ran longer than the limit of {timeout:g} s", status=503
            ) from None
        self.queries_served += 1
        return answer

    def _too_many(self) -> ServiceError:
        return ServiceError(
            "too_many_results",
            f"the result has more than {self.limits.max_results} solutions or triples "
            "(the service's limit); add LIMIT or narrow the query",
            status=413,
        )

    def _evaluate(self, text: str, deadline: float, cancel: threading.Event) -> QueryAnswer:
        """``SemanticMap.query_limited``: streamed on the embedded store, stopped at the
        deadline, the result-size limit or ``cancel``."""
        try:
            return self.map.query_limited(
                text,
                timeout_s=max(1e-3, deadline - time.monotonic()),
                max_rows=self.limits.max_results,
                cancel=cancel,
                pause=None if self.priority is None else self.priority.pause,
            )
        except QueryLimitError as exc:
            if exc.reason == "too_many_results":
                raise self._too_many() from None
            raise _CancelledError from None
        except InvalidInputError as exc:
            raise self._syntax_error(text, str(exc)) from None
        except StoreError as exc:
            status = 502 if self.map.oxigraph_store is None else 500
            raise ServiceError("store_error", f"the store failed: {exc}", status=status) from None

    def _syntax_error(self, text: str, detail: str) -> ServiceError:
        if looks_like_update(text):
            return ServiceError(
                "update_not_allowed",
                "this is a SPARQL Update; the query endpoint is read-only (send updates to "
                "the update endpoint with a credential)",
                status=400,
            )
        return ServiceError("malformed_query", f"malformed SPARQL query: {detail}", status=400)

    def query(self, text: str, *, accept: str | None = None) -> Reply:
        """Evaluate and serialize for the HTTP ``Accept`` header ``accept``.

        Raises
        ------
        ServiceError
            As ``run``, and ``not_acceptable`` (406) if no offered format is acceptable.
        """
        if self.query_process is not None and self.query_process.alive:
            answered = self.query_process.query(text, accept)
            self.queries_served += 1
            return Reply(*answered)
        answer = self.run(text)
        offered = GRAPH_FORMATS if answer.form == "graph" else RESULT_FORMATS
        media = negotiate(accept, offered)
        if media is None:
            raise ServiceError(
                "not_acceptable",
                f"cannot answer in {accept!r}; offered: {', '.join(offered)}",
                status=406,
            )
        return Reply(media, serialize_answer(answer, media))

    # updates --------------------------------------------------------------------------------
    def update(self, text: str, *, agent: str | None = None) -> None:
        """Run a SPARQL Update as one SHACL-checked transaction (the caller checked rights).

        Raises
        ------
        ServiceError
            ``malformed_query`` or ``shape_violation`` (map unchanged), ``store_error``.
        """
        if len(text.encode("utf-8")) > self.limits.max_request_bytes:
            raise ServiceError(
                "bad_request",
                f"an update must be at most {self.limits.max_request_bytes} bytes",
                status=413,
            )
        with self._update_lock:
            try:
                self.map.sparql_update(text, robot=agent)
            except ShapeViolationError as exc:
                raise ServiceError("shape_violation", str(exc), status=422) from None
            except InvalidInputError as exc:
                raise ServiceError("malformed_query", str(exc), status=400) from None
            except StoreError as exc:
                raise ServiceError("store_error", str(exc), status=500) from None
        if self._on_update is not None:
            self._on_update(text)
