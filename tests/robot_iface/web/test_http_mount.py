"""Routes mounted on the SPARQL HTTP server (no robot)."""

from __future__ import annotations

import json
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator

import pytest

from knowledge import SemanticMap
from robot_iface.service._config import ServiceConfig
from robot_iface.service._http import HttpRequest, HttpResponse, SparqlHttpServer
from robot_iface.service._sparql import ServiceError, SparqlEngine

pytestmark = pytest.mark.net


@pytest.fixture
def server() -> Iterator[SparqlHttpServer]:
    smap = SemanticMap.open("memory:")
    engine = SparqlEngine(smap)
    with SparqlHttpServer(engine, ServiceConfig(), host="127.0.0.1", port=0) as http:
        yield http
    engine.close()
    smap.close()


def _route(req: HttpRequest) -> HttpResponse | None:
    if req.path == "/hello":
        body = json.dumps(
            {
                "method": req.method,
                "query": req.query,
                "body": req.body.decode(),
                "x": req.header("X-Test"),
            }
        )
        return HttpResponse(200, body.encode(), "application/json", {"X-Route": "yes"})
    if req.path == "/refuse":
        raise ServiceError("forbidden", "not you", status=403)
    return None


def test_mounted_routes_answer_beside_sparql(server: SparqlHttpServer) -> None:
    server.mount(_route)
    req = urllib.request.Request(server.url + "/hello?a=1", headers={"X-Test": "t"})
    with urllib.request.urlopen(req, timeout=10) as resp:
        assert resp.headers["X-Route"] == "yes"
        assert json.load(resp) == {"method": "GET", "query": "a=1", "body": "", "x": "t"}
    req = urllib.request.Request(server.url + "/hello", data=b"abc", method="POST")
    with urllib.request.urlopen(req, timeout=10) as resp:
        assert json.load(resp)["body"] == "abc"
    with pytest.raises(urllib.error.HTTPError) as info:
        urllib.request.urlopen(server.url + "/refuse", timeout=10)
    assert info.value.code == 403 and json.load(info.value)["message"] == "not you"
    with pytest.raises(urllib.error.HTTPError) as info:
        urllib.request.urlopen(server.url + "/elsewhere", timeout=10)
    assert info.value.code == 404
    # the SPARQL endpoints are not shadowed
    with urllib.request.urlopen(server.url + "/health", timeout=10) as resp:
        assert json.load(resp) == {"status": "ok"}
    q = urllib.parse.quote("ASK { }")
    with urllib.request.urlopen(server.url + "/sparql?query=" + q, timeout=10) as resp:
        assert json.load(resp)["boolean"] is True
