"""SPARQL queries answered in a separate process, from a replica of the map.

Why: reading query solutions into Python and serializing them holds the interpreter lock
(GIL). Under a saturating query load the service's query threads hold it most of the time,
and on a busy machine the thread holding it is often preempted by the operating system,
so every other thread of the process (a robot's control loop, the state publisher) stops
until that thread runs again: measured, the 100 Hz loop of the load benchmark then lost 8-20 %
of its time in stops over 100 ms against 3-5 % for the same loop in a process of its own,
whatever the threads' priority or the number of concurrent evaluations.

``QueryProcess`` moves that work out: a child process (``spawn``) holds an in-memory copy of
the map (``SemanticMap.replicate``: the store's N-Quads at start, then every write as one
SPARQL update, in commit order) and answers queries with the same ``SparqlEngine`` and the
same limits. The service process only passes the query text in and the serialized answer
out. A write is sent to the replica before the write call returns, and the replica applies
messages in order, so a query sent after a write sees it (read your writes). Updates
still run in the service process (SHACL-checked, events), only queries go to the child.
"""

from __future__ import annotations

import contextlib
import itertools
import multiprocessing as mp
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from knowledge import SemanticMap
from robot_iface.service._config import Limits

__all__ = ["QueryProcess"]


class QueryProcess:
    """A child process answering SPARQL queries from a replica of ``smap``.

    Parameters
    ----------
    smap : the served map (embedded or memory; ``SemanticMap.replicate``).
    limits : the query limits (time, result size, concurrent evaluations in the child).

    Raises
    ------
    InvalidInputError
        ``smap`` is a remote map.
    """

    def __init__(self, smap: SemanticMap, limits: Limits) -> None:
        ctx = mp.get_context("spawn")  # never fork a process with threads (zenoh)
        self._conn, child = ctx.Pipe()
        self._send_lock = threading.Lock()
        self._pending: dict[int, Future[tuple[str, Any]]] = {}
        self._ids = itertools.count(1)
        self._closed = False
        self.limits = limits
        self._proc = ctx.Process(
            target=_child_main,
            args=(child, _limits_args(limits)),
            name="artimap-queries",
            daemon=True,
        )
        self._proc.start()
        child.close()
        self._stop_replication: Callable[[], None] = _nothing
        try:
            dump, self._stop_replication = smap.replicate(self._on_write)
            # the dump goes first: every write after it is queued behind it on the pipe
            self._send(("load", dump))
            self._reader = threading.Thread(target=self._read, name="query-replies", daemon=True)
            self._reader.start()
            self._call(("ping",), timeout_s=120)
        except BaseException:
            self.close()
            raise

    # service side ---------------------------------------------------------------------------
    def _send(self, msg: tuple[Any, ...]) -> None:
        with self._send_lock:
            self._conn.send(msg)

    def _on_write(self, update: str) -> None:
        if self._closed or not self._proc.is_alive():
            return
        try:
            self._send(("update", update))
        except (OSError, ValueError):  # the child is gone: queries are answered in-process
            return

    def _read(self) -> None:
        while True:
            try:
                qid, kind, payload = self._conn.recv()
            except (EOFError, OSError):
                break
            fut = self._pending.pop(qid, None)
            if fut is not None and not fut.done():
                fut.set_result((kind, payload))
        for fut in list(self._pending.values()):
            if not fut.done():
                fut.set_result(("error", ("internal", "the query process stopped", 503)))
        self._pending.clear()

    def _call(self, msg: tuple[Any, ...], *, timeout_s: float) -> tuple[str, Any]:
        qid = next(self._ids)
        fut: Future[tuple[str, Any]] = Future()
        self._pending[qid] = fut
        try:
            self._send((msg[0], qid, *msg[1:]))
        except (OSError, ValueError):
            self._pending.pop(qid, None)
            return "error", ("internal", "the query process is not running", 503)
        try:
            return fut.result(timeout=timeout_s)
        except FutureTimeout:
            self._pending.pop(qid, None)
            return "error", ("timeout", f"no answer from the query process in {timeout_s:g} s", 503)

    def query(self, text: str, accept: str | None) -> tuple[str, bytes]:
        """(media type, body) of the answer, as ``SparqlEngine.query``.

        Raises
        ------
        ServiceError
            As ``SparqlEngine.query`` (the child's error, with its code and status).
        """
        from robot_iface.service._sparql import ServiceError

        kind, payload = self._call(
            ("query", text, accept), timeout_s=self.limits.query_timeout_s * 2 + 5.0
        )
        if kind == "answer":
            media, body = payload
            return str(media), bytes(body)
        code, message, status = payload
        raise ServiceError(str(code), str(message), status=int(status))

    @property
    def alive(self) -> bool:
        return self._proc.is_alive()

    def close(self) -> None:
        """Stop the replication and the child."""
        if self._closed:
            return
        self._closed = True
        self._stop_replication()
        with contextlib.suppress(Exception):
            self._send(("stop", 0))
        self._proc.join(timeout=10)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=10)
        with contextlib.suppress(Exception):
            self._conn.close()


def _nothing() -> None:
    pass


def _limits_args(limits: Limits) -> dict[str, Any]:
    return {
        "query_timeout_s": limits.query_timeout_s,
        "max_results": limits.max_results,
        "max_concurrent_queries": limits.max_concurrent_queries,
        "max_request_bytes": limits.max_request_bytes,
    }


# the child ---------------------------------------------------------------------------------
class _Replica:
    """What ``SparqlEngine`` needs of a map: streamed, limited queries on a store."""

    def __init__(self) -> None:
        import pyoxigraph as ox

        self.store = ox.Store()
        self.oxigraph_store = self.store

    def query_limited(self, sparql: str, **kwargs: Any) -> Any:
        from knowledge._results import evaluate_limited

        return evaluate_limited(self.store, sparql, **kwargs)


def _child_main(conn: Any, limits_args: dict[str, Any]) -> None:  # pragma: no cover - child
    import dataclasses

    import pyoxigraph as ox

    from robot_iface.service._sparql import ServiceError, SparqlEngine

    fields = {f.name for f in dataclasses.fields(Limits)}
    limits = Limits(**{k: v for k, v in limits_args.items() if k in fields})
    replica = _Replica()
    engine = SparqlEngine(replica, limits=limits, priority=None)  # type: ignore[arg-type]
    send_lock = threading.Lock()
    pool = ThreadPoolExecutor(max_workers=limits.max_concurrent_queries + 2)

    def reply(qid: int, kind: str, payload: Any) -> None:
        with send_lock:
            conn.send((qid, kind, payload))

    def answer(qid: int, text: str, accept: str | None) -> None:
        try:
            r = engine.query(text, accept=accept)
            reply(qid, "answer", (r.content_type, r.body))
        except ServiceError as exc:
            reply(qid, "error", (exc.code, exc.message, exc.status))
        except Exception as exc:  # never let a query take the child down
            reply(qid, "error", ("internal", f"{type(exc).__name__}: {exc}", 500))

    try:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                return
            kind = msg[0]
            if kind == "stop":
                return
            if kind == "load":
                if msg[1]:
                    replica.store.load(msg[1], format=ox.RdfFormat.N_QUADS)
            elif kind == "update":
                replica.store.update(msg[1])
            elif kind == "ping":
                reply(msg[1], "answer", ("text/plain", b"pong"))
            elif kind == "query":
                pool.submit(answer, msg[1], msg[2], msg[3])
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
        engine.close()
