"""Bad input over the wire: task JSON and SPARQL over zenoh, SPARQL over HTTP, updates with
and without credentials, SPARQL injection payloads in task IRIs. Every request gets a reply
(a result or a documented error), the service keeps serving, and a refused request leaves
the map unchanged. Each test prints how many inputs it tried."""

from __future__ import annotations

import json
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from articulation.errors import RobotLinkError
from knowledge import SemanticMap
from robot_iface.service import (
    ServeOptions,
    Service,
    ServiceError,
    TaskContext,
    TaskOutcome,
    TaskRequest,
    ZenohClient,
    load_config,
    resolve_object,
)
from tests.fuzz.helpers import ERROR_CODES, INJECTIONS, fingerprint, fuzz, json_values, mutated
from tests.robot_iface.service.helpers import TOKEN, fill_map, free_port, object_iri, write_config

pytestmark = pytest.mark.net

VALID_QUERY = (
    "PREFIX am: <https://w3id.org/artimap#> SELECT ?o ?l WHERE { ?o a am:Drawer ; am:label ?l "
    'FILTER(STRSTARTS(?l, "drawer")) } ORDER BY ?o LIMIT 5'
)
VALID_UPDATE = (
    f'INSERT DATA {{ <{object_iri(0)}> <http://www.w3.org/2000/01/rdf-schema#comment> "fuzz" }}'
)


class NoOpExecutor:
    """Accepted tasks end at once and write nothing (the map must stay unchanged)."""

    def __init__(self, smap: SemanticMap) -> None:
        self.smap = smap

    def resolve(self, request: TaskRequest) -> str:
        return resolve_object(self.smap, request)  # what the simulated robot uses

    def __call__(self, request: TaskRequest, object_iri: str, context: TaskContext) -> TaskOutcome:
        return TaskOutcome(True, object=object_iri)


class Served:
    def __init__(self, service: Service, client: ZenohClient, http: str) -> None:
        self.service = service
        self.client = client
        self.http = http

    @property
    def map(self) -> SemanticMap:
        return self.service.map

    def alive(self) -> None:
        """The service still answers over both transports."""
        assert self.client.select("ASK {}")["boolean"] is True
        with urllib.request.urlopen(self.http + "/health", timeout=10) as r:
            assert r.status == 200


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    cfg = load_config(write_config(tmp_path_factory.mktemp("fuzz") / "serve.toml"))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    smap = SemanticMap.open("memory:")
    fill_map(smap, 3)
    options = ServeOptions(map="memory:", zenoh_listen=(endpoint,), http="127.0.0.1:0", config=cfg)
    with Service(options, smap=smap) as service:
        service.add_robot("r1", executor=NoOpExecutor(smap))
        assert service.http is not None
        with ZenohClient([endpoint], token=TOKEN, timeout_s=15) as client:
            yield Served(service, client, service.http.url)
    smap.close()


def _zenoh_reply(served: Served, key: str, payload: bytes, *, auth: bool) -> Any:
    """The decoded reply, or the ServiceError's code; a missing reply fails the test."""
    try:
        _, _, body = served.client.request(key, payload, auth=auth)[0]
    except ServiceError as exc:
        assert exc.code in ERROR_CODES, (exc.code, str(exc))
        return exc.code
    except RobotLinkError as exc:  # no reply at all: the service hung or died
        pytest.fail(f"no reply to {payload[:200]!r}: {exc}")
    return body


task_dicts = st.fixed_dictionaries(
    {},
    optional={
        "action": st.sampled_from(["open", "close", "explore", "cancel"]) | json_values(),
        "object": st.sampled_from([object_iri(0), object_iri(7), *INJECTIONS]) | json_values(),
        "point": st.lists(st.floats() | st.integers(), max_size=4) | json_values(),
        "to": st.floats() | json_values(),
        "task": st.text(max_size=20) | json_values(),
        "extra": json_values(),
    },
)
valid_tasks = st.builds(
    lambda action, i, to: {"action": action, "object": object_iri(i), **to},
    st.sampled_from(["open", "close", "explore"]),
    st.integers(0, 2),
    st.just({}),
) | st.builds(
    lambda p: {"action": "open", "point": p},
    st.lists(st.floats(-3, 3), min_size=3, max_size=3),
)
task_payloads = (
    valid_tasks.map(lambda d: json.dumps(d).encode())
    | task_dicts.map(lambda d: json.dumps(d).encode())
    | json_values().map(lambda v: json.dumps(v).encode())
    | st.binary(max_size=200)
    | st.text(max_size=200).map(str.encode)
)


def test_fuzz_task_requests_over_zenoh(served: Served) -> None:
    before = fingerprint(served.map)
    tried: list[int] = [0, 0]

    @fuzz(400)
    @given(payload=task_payloads)
    def check(payload: bytes) -> None:
        tried[0] += 1
        out = _zenoh_reply(served, "artimap/robot/r1/task", payload, auth=True)
        if isinstance(out, bytes):
            reply = json.loads(out)
            assert reply.get("status") in {"accepted", "cancelled", "succeeded", "failed"}, reply
            tried[1] += 1

    check()
    served.alive()
    assert fingerprint(served.map) == before  # no task input changed the map
    print(f"fuzz task JSON over zenoh: {tried[0]} inputs, {tried[1]} accepted")
    assert tried[0] >= 400


def test_injection_payloads_in_task_iris_are_refused(served: Served) -> None:
    before = fingerprint(served.map)
    for payload in INJECTIONS:
        for action in ("open", "close", "explore"):
            req = json.dumps({"action": action, "object": payload}).encode()
            code = _zenoh_reply(served, "artimap/robot/r1/task", req, auth=True)
            assert code in {"bad_request", "unknown_object"}, (payload, code)
        # a valid IRI prefix followed by a payload names no object either
        req = json.dumps({"action": "open", "object": object_iri(0) + payload}).encode()
        assert _zenoh_reply(served, "artimap/robot/r1/task", req, auth=True) in {
            "bad_request",
            "unknown_object",
        }
    assert fingerprint(served.map) == before
    served.alive()
    print(f"injection payloads in task IRIs: {len(INJECTIONS) * 4} requests, all refused")


valid_queries = st.builds(
    lambda n, s: VALID_QUERY.replace("LIMIT 5", f"LIMIT {n}").replace('"drawer"', json.dumps(s)),
    st.integers(0, 10**6),
    st.text(max_size=20),
)
sparql_payloads = (
    valid_queries
    | mutated(VALID_QUERY)
    | mutated(VALID_UPDATE)
    | st.text(max_size=300)
    | st.binary(max_size=200).map(lambda b: b.decode("latin-1"))
    | st.sampled_from(INJECTIONS)
)


def _utf8(text: str) -> bytes:
    return text.encode("utf-8", "surrogatepass")


def test_fuzz_sparql_over_zenoh(served: Served) -> None:
    before = fingerprint(served.map)
    tried = [0, 0]

    def check(payload: bytes) -> None:
        tried[0] += 1
        out = _zenoh_reply(served, "artimap/kb/sparql", payload, auth=False)
        tried[1] += isinstance(out, bytes)

    fuzz(400)(given(payload=sparql_payloads.map(_utf8) | st.binary(max_size=200))(check))()
    assert fingerprint(served.map) == before
    served.alive()
    print(f"fuzz SPARQL over zenoh: {tried[0]} inputs, {tried[1]} answered with results")
    assert tried[0] >= 400


def test_fuzz_updates_over_zenoh(served: Served) -> None:
    """Without a token: always refused, nothing changes. With one: a refused update
    changes nothing, an accepted one leaves a map that passes SHACL."""
    tried = [0, 0]

    def check(text: str, auth: bool) -> None:
        tried[0] += 1
        before = fingerprint(served.map)
        client = served.client
        token, client.token = client.token, (TOKEN if auth else None)
        try:
            out = _zenoh_reply(served, "artimap/kb/update", text.encode(), auth=auth)
        finally:
            client.token = token
        if not auth:
            assert out == "unauthorised", out
        if isinstance(out, str):
            assert fingerprint(served.map) == before, (text, out)
        else:
            tried[1] += 1
            assert served.map.validate() == []

    fuzz(150)(
        given(text=mutated(VALID_UPDATE) | st.text(max_size=100), auth=st.booleans())(check)
    )()
    served.alive()
    print(f"fuzz SPARQL updates over zenoh: {tried[0]} inputs, {tried[1]} accepted (valid)")


http_bodies = st.sampled_from(
    [
        "application/sparql-query",
        "application/x-www-form-urlencoded",
        "text/plain",
        "application/json",
        "",
        "multipart/form-data; boundary=x",
    ]
)
accepts = st.sampled_from(
    [
        "application/sparql-results+json",
        "application/sparql-results+xml",
        "text/csv",
        "text/tab-separated-values",
        "text/turtle",
        "image/png",
        "*/*",
        "",
        ";;;",
    ]
)


def test_fuzz_sparql_over_http(served: Served) -> None:
    before = fingerprint(served.map)
    tried = [0, 0]
    statuses: dict[int, int] = {}

    def check(text: str, method: str, ctype: str, accept: str, path: str) -> None:
        tried[0] += 1
        url = served.http + path
        headers = {"Accept": accept} if accept else {}
        if method == "GET":
            req = urllib.request.Request(
                url + "?query=" + urllib.parse.quote(text, safe=""), headers=headers
            )
        else:
            body = (
                urllib.parse.urlencode({"query": text}).encode()
                if ctype.startswith("application/x-www")
                else text.encode("utf-8", "surrogatepass")
            )
            if ctype:
                headers["Content-Type"] = ctype
            req = urllib.request.Request(url, data=body, headers=headers, method="POST")
        try:
            with urllib.request.urlopen(req, timeout=15) as resp:
                status = resp.status
                resp.read()
        except urllib.error.HTTPError as exc:
            status = exc.code
            body = exc.read()
            if status != 404 or path == "/sparql":
                err = json.loads(body)
                assert err["error"] in ERROR_CODES, err
        statuses[status] = statuses.get(status, 0) + 1
        assert status < 500 or status == 503, (status, text[:200])
        tried[1] += status == 200

    fuzz(400)(
        given(
            text=sparql_payloads,
            method=st.sampled_from(["GET", "POST"]),
            ctype=http_bodies,
            accept=accepts,
            path=st.sampled_from(["/sparql", "/sparql", "/update", "/nope"]),
        )(check)
    )()
    assert fingerprint(served.map) == before  # no token was sent: nothing may change
    served.alive()
    print(f"fuzz SPARQL over HTTP: {tried[0]} inputs, statuses {dict(sorted(statuses.items()))}")
    assert tried[0] >= 400


def test_update_without_credentials_over_http_changes_nothing(served: Served) -> None:
    before = fingerprint(served.map)
    for auth in (None, "Bearer wrong-token-123456", "Basic eDp5", "Bearer "):
        headers = {"Content-Type": "application/sparql-update"}
        if auth:
            headers["Authorization"] = auth
        req = urllib.request.Request(
            served.http + "/update", data=VALID_UPDATE.encode(), headers=headers, method="POST"
        )
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(req, timeout=10)
        assert err.value.code in (401, 403)
    assert fingerprint(served.map) == before
