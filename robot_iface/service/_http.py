"""The SPARQL 1.1 Protocol over HTTP: ``/sparql`` (read-only) and ``/update`` (bearer token).

- ``GET /sparql?query=...``, ``POST /sparql`` with ``application/x-www-form-urlencoded``
  (``query=...``) or ``application/sparql-query``; the answer's format follows ``Accept``
  (SPARQL results JSON, XML, CSV, TSV; Turtle, N-Triples or RDF/XML for graph queries).
- ``POST /update`` with ``application/sparql-update`` or a form (``update=...``) and the
  header ``Authorization: Bearer TOKEN`` naming a credential with the ``update`` scope.
- ``GET /health``: ``{"status": "ok"}``.
- Mounted routes (``SparqlHttpServer.mount``): other resources, e.g. the operator page
  (``robot_iface.service._web``), answer any path the SPARQL endpoints do not own.

Errors are JSON bodies ``{"error": CODE, "message": ...}`` with a fitting status: 400
malformed query or update sent as a query, 401 no credential, 403 a credential without the
right, 404, 405, 406, 411, 413, 415, 422 SHACL violation, 503 time limit or busy.
"""

from __future__ import annotations

import json
import threading
import urllib.parse
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from types import TracebackType
from typing import Any

from robot_iface.service._config import ServiceConfig
from robot_iface.service._sparql import ServiceError, SparqlEngine

__all__ = ["HttpRequest", "HttpResponse", "Route", "SparqlHttpServer", "parse_host_port"]

_FORM = "application/x-www-form-urlencoded"


@dataclass(frozen=True, slots=True, eq=False)
class HttpRequest:
    """A request as a mounted route sees it.

    Attributes
    ----------
    method : ``GET``, ``HEAD`` or ``POST``.
    path : the URL path without a trailing ``/`` (``/`` for the root).
    query : the raw query string.
    headers : request headers, names in lower case.
    body : the request body (POST; at most the configured request size).
    """

    method: str
    path: str
    query: str
    headers: Mapping[str, str]
    body: bytes = b""

    def header(self, name: str) -> str:
        """A header's value (any case of ``name``), ``""`` if absent."""
        return str(self.headers.get(name.lower(), "") or "")


@dataclass(frozen=True, slots=True, eq=False)
class HttpResponse:
    """What a mounted route answers: status, body, content type and extra headers."""

    status: int
    body: bytes
    content_type: str
    headers: dict[str, str] = field(default_factory=dict)


#: A mounted route: ``(request) -> response``, or ``None`` if the path is not its own.
#: It may raise ``ServiceError`` (answered as a JSON error with its status).
Route = Callable[[HttpRequest], HttpResponse | None]


def parse_host_port(text: str) -> tuple[str, int]:
    """``"HOST:PORT"`` -> (host, port); port 0 picks a free one.

    Raises
    ------
    ServiceError
        ``bad_request`` if ``text`` is not HOST:PORT with a port in 0..65535.
    """
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ServiceError("bad_request", f"expected HOST:PORT, e.g. 127.0.0.1:8080 (got {text!r})")
    return host.strip("[]"), int(port)


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    protocol_version = "HTTP/1.1"
    timeout = 30  # seconds a client may take to send its request (slow clients)
    server_version = "artimap"
    # one write per response (headers + body) and no Nagle delay on keep-alive connections
    wbufsize = 1 << 16
    disable_nagle_algorithm = True

    def log_message(self, format: str, *args: Any) -> None:
        pass  # the service is quiet; errors go back to the client

    # helpers --------------------------------------------------------------------------------
    def _send(
        self, status: int, body: bytes, content_type: str, extra: dict[str, str] | None = None
    ) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        for k, v in (extra or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _error(self, err: ServiceError) -> None:
        extra = {}
        if err.status == 401:
            extra["WWW-Authenticate"] = 'Bearer realm="artimap"'
        if err.status == 405:
            extra["Allow"] = "GET, POST" if self.path.startswith("/sparql") else "POST"
        body = json.dumps(err.as_json()).encode("utf-8")
        self._send(err.status, body, "application/json", extra)

    def _body(self) -> bytes:
        length = self.headers.get("Content-Length")
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            raise ServiceError(
                "bad_request",
                "chunked request bodies are not supported; send Content-Length",
                status=411,
            )
        if length is None:
            raise ServiceError("bad_request", "a POST needs a Content-Length header", status=411)
        try:
            n = int(length)
        except ValueError:
            raise ServiceError("bad_request", f"bad Content-Length {length!r}") from None
        limit = self.server.engine.limits.max_request_bytes
        if n < 0 or n > limit:
            raise ServiceError(
                "bad_request", f"request body must be at most {limit} bytes (got {n})", status=413
            )
        return self.rfile.read(n)

    def _decode(self, raw: bytes) -> str:
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ServiceError("bad_request", "the request body must be UTF-8") from None

    def _form(self, text: str, key: str) -> str:
        try:
            params = urllib.parse.parse_qs(
                text, keep_blank_values=True, strict_parsing=False, max_num_fields=100
            )
        except ValueError as exc:
            raise ServiceError("bad_request", f"bad form: {exc}") from None
        for unsupported in (
            "default-graph-uri",
            "named-graph-uri",
            "using-graph-uri",
            "using-named-graph-uri",
        ):
            if params.get(unsupported):
                raise ServiceError(
                    "bad_request",
                    f"the parameter {unsupported!r} is not supported; use FROM / GRAPH in the query",
                )
        values = params.get(key)
        if not values:
            other = "update" if key == "query" else "query"
            if params.get(other):
                if key == "query":
                    raise ServiceError(
                        "update_not_allowed",
                        "the query endpoint is read-only; send updates to /update with a bearer token",
                    )
                raise ServiceError("bad_request", "the update endpoint takes 'update', not 'query'")
            raise ServiceError("bad_request", f"missing the {key!r} parameter")
        if len(values) > 1:
            raise ServiceError(
                "bad_request", f"exactly one {key!r} parameter is allowed (got {len(values)})"
            )
        return values[0]

    def _media(self) -> str:
        return self.headers.get("Content-Type", "").split(";")[0].strip().lower()

    # dispatch -------------------------------------------------------------------------------
    def _guard(self, fn: Any) -> None:
        try:
            fn()
        except ServiceError as err:
            self._error(err)
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True
        except Exception as exc:  # never let a request take the service down
            self._error(
                ServiceError("internal", f"internal error: {type(exc).__name__}: {exc}", status=500)
            )

    def do_GET(self) -> None:
        self._guard(self._get)

    def do_HEAD(self) -> None:
        self._guard(self._get)

    def do_POST(self) -> None:
        self._guard(self._post)

    def do_PUT(self) -> None:
        self._guard(self._other)

    def do_DELETE(self) -> None:
        self._guard(self._other)

    def _other(self) -> None:
        raise ServiceError(
            "method_not_allowed", f"{self.command} is not supported here", status=405
        )

    def _route(self) -> tuple[str, str]:
        parts = urllib.parse.urlsplit(self.path)
        return parts.path.rstrip("/") or "/", parts.query

    def _mounted(self, path: str, query: str, body: bytes) -> bool:
        """Answer through a mounted route; True if one did."""
        if not self.server.routes:
            return False
        headers = {k.lower(): v for k, v in self.headers.items()}
        request = HttpRequest(self.command, path, query, headers, body)
        for route in self.server.routes:
            reply = route(request)
            if reply is not None:
                self._send(reply.status, reply.body, reply.content_type, reply.headers)
                return True
        return False

    def _get(self) -> None:
        path, query = self._route()
        if path not in ("/health", "/sparql", "/update") and self._mounted(path, query, b""):
            return
        if path == "/health":
            self._send(200, b'{"status": "ok"}', "application/json")
        elif path == "/sparql":
            if not query:
                raise ServiceError(
                    "bad_request", "missing the 'query' parameter: GET /sparql?query=..."
                )
            self._answer(self._form(query, "query"))
        elif path == "/update":
            raise ServiceError("method_not_allowed", "updates must be POSTed", status=405)
        else:
            raise ServiceError(
                "not_found", f"no resource {path!r}; try /sparql or /update", status=404
            )

    def _post(self) -> None:
        path, query = self._route()
        if path not in ("/sparql", "/update") and self.server.routes:
            if self._mounted(path, query, self._body()):
                return
            raise ServiceError(
                "not_found", f"no resource {path!r}; try /sparql or /update", status=404
            )
        if path not in ("/sparql", "/update"):
            self._body_discard()
            raise ServiceError(
                "not_found", f"no resource {path!r}; try /sparql or /update", status=404
            )
        if path == "/update":
            self._authorise()
        raw = self._body()
        media = self._media()
        if path == "/sparql":
            if media == _FORM:
                text = self._form(self._decode(raw), "query")
            elif media == "application/sparql-query":
                text = self._decode(raw)
            elif media == "application/sparql-update":
                raise ServiceError(
                    "update_not_allowed",
                    "the query endpoint is read-only; send updates to /update with a bearer token",
                )
            else:
                raise ServiceError(
                    "unsupported_media_type",
                    f"POST /sparql takes {_FORM} or application/sparql-query (got {media or 'none'!r})",
                    status=415,
                )
            self._answer(text)
            return
        if media == _FORM:
            text = self._form(self._decode(raw), "update")
        elif media == "application/sparql-update":
            text = self._decode(raw)
        else:
            raise ServiceError(
                "unsupported_media_type",
                f"POST /update takes {_FORM} or application/sparql-update (got {media or 'none'!r})",
                status=415,
            )
        self.server.engine.update(text, agent=None)
        self._send(204, b"", "text/plain")

    def _body_discard(self) -> None:
        try:
            n = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            n = 0
        if 0 < n <= self.server.engine.limits.max_request_bytes:
            self.rfile.read(n)
        else:
            self.close_connection = True

    def _authorise(self) -> None:
        auth = self.headers.get("Authorization", "")
        scheme, _, token = auth.partition(" ")
        if not auth or scheme.lower() != "bearer" or not token.strip():
            self._body_discard()
            raise ServiceError(
                "unauthorised",
                "updates need 'Authorization: Bearer TOKEN' with a credential from the service config",
                status=401,
            )
        if self.server.config.authorise(token.strip(), "update") is None:
            self._body_discard()
            raise ServiceError("forbidden", "this credential may not update the map", status=403)

    def _answer(self, text: str) -> None:
        reply = self.server.engine.query(text, accept=self.headers.get("Accept"))
        ctype = reply.content_type
        if ctype.startswith("text/") or ctype.endswith("+xml") or ctype.endswith("+json"):
            ctype += "; charset=utf-8"
        self._send(200, reply.body, ctype)


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(
        self, address: tuple[str, int], engine: SparqlEngine, config: ServiceConfig
    ) -> None:
        self.engine = engine
        self.config = config
        self.routes: list[Route] = []
        super().__init__(address, _Handler)


class SparqlHttpServer:
    """The HTTP endpoint in a background thread; a context manager.

    Parameters
    ----------
    engine : the SPARQL engine to serve.
    config : credentials (bearer tokens for ``/update``).
    host, port : where to listen; port 0 picks a free port (see ``port``).

    Examples
    --------
    >>> with SparqlHttpServer(engine, config, host="127.0.0.1", port=0) as http:  # doctest: +SKIP
    ...     print(http.url + "/sparql")
    """

    def __init__(
        self, engine: SparqlEngine, config: ServiceConfig, *, host: str = "127.0.0.1", port: int = 0
    ) -> None:
        self._server = _Server((host, port), engine, config)
        self._thread: threading.Thread | None = None

    def mount(self, route: Route) -> None:
        """Also answer requests through ``route`` (tried in order of mounting for every path
        other than ``/health``, ``/sparql`` and ``/update``); safe while serving."""
        self._server.routes = [*self._server.routes, route]

    @property
    def config(self) -> ServiceConfig:
        """The service configuration (credentials) the endpoint checks."""
        return self._server.config

    @property
    def port(self) -> int:
        """The port listened on."""
        return int(self._server.server_address[1])

    @property
    def url(self) -> str:
        """``http://HOST:PORT`` of the endpoint."""
        host = str(self._server.server_address[0])
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}"

    def start(self) -> SparqlHttpServer:
        """Serve in a daemon thread."""
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._server.serve_forever,
                kwargs={"poll_interval": 0.2},
                name="artimap-http",
                daemon=True,
            )
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the socket."""
        if self._thread is not None:
            self._server.shutdown()
            self._thread.join(timeout=5)
            self._thread = None
        self._server.server_close()

    def __enter__(self) -> SparqlHttpServer:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
