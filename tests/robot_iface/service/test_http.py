"""The SPARQL 1.1 HTTP endpoint, against a standard client (SPARQLWrapper) in another process."""

from __future__ import annotations

import json
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from knowledge import SemanticMap
from robot_iface.service import Limits, ServiceError, SparqlEngine, SparqlHttpServer, load_config
from tests.robot_iface.service.helpers import (
    READ_TOKEN,
    TOKEN,
    fill_map,
    object_iri,
    run_client,
    write_config,
)

pytestmark = pytest.mark.net

COUNT_DRAWERS = "SELECT (COUNT(?o) AS ?n) WHERE { ?o a <https://w3id.org/artimap#Drawer> }"
N_DRAWERS = 12


class Served:
    def __init__(self, smap: SemanticMap, http: SparqlHttpServer) -> None:
        self.map = smap
        self.http = http
        self.url = http.url

    def drawers(self) -> int:
        res = self.map.query(COUNT_DRAWERS)
        assert isinstance(res, dict)
        return int(res["results"]["bindings"][0]["n"]["value"])


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    cfg = load_config(write_config(tmp_path_factory.mktemp("cfg") / "serve.toml"))
    smap = SemanticMap.open("memory:")
    fill_map(smap, N_DRAWERS)
    engine = SparqlEngine(smap, limits=cfg.limits)
    with SparqlHttpServer(engine, cfg, host="127.0.0.1", port=0) as http:
        yield Served(smap, http)
    engine.close()
    smap.close()


def request(
    url: str,
    *,
    data: bytes | None = None,
    headers: dict[str, str] | None = None,
    method: str | None = None,
) -> tuple[int, str, bytes]:
    req = urllib.request.Request(url, data=data, headers=headers or {}, method=method)
    try:
        with urllib.request.urlopen(req, timeout=20) as resp:
            return resp.status, resp.headers.get("Content-Type", ""), resp.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.headers.get("Content-Type", ""), exc.read()


SPARQLWRAPPER_CLIENT = """
import json, sys
from SPARQLWrapper import SPARQLWrapper, JSON, XML, CSV, TSV, TURTLE, POST, GET
url, token = sys.argv[1], sys.argv[2]
out = {}
q = "SELECT ?o ?label WHERE { ?o a <https://w3id.org/artimap#Drawer> ; <https://w3id.org/artimap#label> ?label } ORDER BY ?o"
for name, fmt in (("json", JSON), ("xml", XML), ("csv", CSV), ("tsv", TSV)):
    for method in (GET, POST):
        s = SPARQLWrapper(url + "/sparql")
        s.setQuery(q)
        s.setReturnFormat(fmt)
        s.setMethod(method)
        res = s.query()
        body = res.convert()
        if name == "json":
            out[f"{name}-{method}"] = [b["label"]["value"] for b in body["results"]["bindings"]]
        elif name == "xml":
            out[f"{name}-{method}"] = len(body.getElementsByTagName("result"))
        else:
            out[f"{name}-{method}"] = body.decode().splitlines()
        out[f"ctype-{name}"] = res.info()["content-type"]
s = SPARQLWrapper(url + "/sparql")
s.setQuery("ASK { ?o a <https://w3id.org/artimap#Drawer> }")
s.setReturnFormat(JSON)
out["ask"] = s.query().convert()["boolean"]
s = SPARQLWrapper(url + "/sparql")
s.setQuery("CONSTRUCT { ?o a ?t } WHERE { ?o a ?t . FILTER(?t = <https://w3id.org/artimap#Drawer>) }")
s.setReturnFormat(TURTLE)
out["construct"] = s.query().convert().decode()
s = SPARQLWrapper(url + "/sparql")
s.setQuery("CONSTRUCT { ?o a ?t } WHERE { ?o a ?t . FILTER(?t = <https://w3id.org/artimap#Drawer>) }")
out["construct-rdfxml"] = len(s.query().convert())
u = SPARQLWrapper(url + "/sparql", updateEndpoint=url + "/update")
u.setMethod(POST)
u.addCustomHttpHeader("Authorization", "Bearer " + token)
u.setQuery('INSERT DATA { <https://w3id.org/artimap/data/object/drawer0> <http://www.w3.org/2000/01/rdf-schema#comment> "from SPARQLWrapper" }')
out["update"] = u.query().response.status
print(json.dumps(out))
"""


def test_sparqlwrapper_in_another_process(served: Served) -> None:
    proc = run_client(SPARQLWRAPPER_CLIENT, served.url, TOKEN)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    labels = [f"drawer {i}" for i in range(N_DRAWERS)]
    assert sorted(out["json-GET"]) == sorted(labels)
    assert out["json-POST"] == out["json-GET"]
    assert out["xml-GET"] == out["xml-POST"] == N_DRAWERS
    assert out["csv-GET"][0] == "o,label" and len(out["csv-GET"]) == N_DRAWERS + 1
    assert out["tsv-GET"][0] == "?o\t?label" and out["tsv-POST"] == out["tsv-GET"]
    assert '"drawer 0"' in "\n".join(out["tsv-GET"])
    assert out["ctype-json"].startswith("application/sparql-results+json")
    assert out["ctype-xml"].startswith("application/sparql-results+xml")
    assert out["ctype-csv"].startswith("text/csv")
    assert out["ctype-tsv"].startswith("text/tab-separated-values")
    assert out["ask"] is True
    assert out["construct"].count("artimap#Drawer") == N_DRAWERS
    assert out["construct-rdfxml"] == N_DRAWERS
    assert out["update"] == 204
    res = served.map.query(
        "SELECT ?c WHERE { <"
        + object_iri(0)
        + "> <http://www.w3.org/2000/01/rdf-schema#comment> ?c }"
    )
    assert isinstance(res, dict)
    assert [b["c"]["value"] for b in res["results"]["bindings"]] == ["from SPARQLWrapper"]


def _error(status: int, body: bytes) -> str:
    data = json.loads(body)
    assert set(data) == {"error", "message"} and data["message"]
    return str(data["error"])


def test_bad_queries_get_clear_errors_and_service_keeps_serving(served: Served) -> None:
    base = served.url
    cases: list[tuple[str, dict[str, object], int, str]] = [
        ("/sparql?query=" + urllib.parse.quote("SELEC ?x"), {}, 400, "malformed_query"),
        ("/sparql", {}, 400, "bad_request"),
        ("/sparql?foo=1", {}, 400, "bad_request"),
        (
            "/sparql?query=" + urllib.parse.quote("INSERT DATA { <a:b> <a:c> <a:d> }"),
            {},
            400,
            "update_not_allowed",
        ),
        (
            "/sparql",
            {
                "data": b"INSERT DATA { <a:b> <a:c> <a:d> }",
                "headers": {"Content-Type": "application/sparql-update"},
            },
            400,
            "update_not_allowed",
        ),
        (
            "/sparql",
            {
                "data": b"update=INSERT+DATA+%7B+%3Ca%3Ab%3E+%3Ca%3Ac%3E+%3Ca%3Ad%3E+%7D",
                "headers": {"Content-Type": "application/x-www-form-urlencoded"},
            },
            400,
            "update_not_allowed",
        ),
        (
            "/sparql",
            {"data": b"SELECT * {}", "headers": {"Content-Type": "text/plain"}},
            415,
            "unsupported_media_type",
        ),
        (
            "/sparql",
            {"data": b"\xff\xfe", "headers": {"Content-Type": "application/sparql-query"}},
            400,
            "bad_request",
        ),
        (
            "/sparql?query=" + urllib.parse.quote("SELECT * WHERE { ?s ?p ?o }"),
            {"headers": {"Accept": "image/png"}},
            406,
            "not_acceptable",
        ),
        (
            "/sparql?query=" + urllib.parse.quote("SELECT * WHERE { GRAPH ?g { ?s ?p ?o } }"),
            {},
            413,
            "too_many_results",
        ),
        ("/nowhere", {}, 404, "not_found"),
        ("/update", {}, 405, "method_not_allowed"),
        ("/sparql", {"method": "DELETE"}, 405, "method_not_allowed"),
    ]
    for path, kw, status, code in cases:
        got_status, ctype, body = request(base + path, **kw)  # type: ignore[arg-type]
        assert (got_status, _error(got_status, body)) == (status, code), path
        assert ctype == "application/json"
    status, _, body = request(base + "/sparql?query=" + urllib.parse.quote(COUNT_DRAWERS))
    assert status == 200 and json.loads(body)["results"]["bindings"][0]["n"]["value"] == str(
        N_DRAWERS
    )
    assert request(base + "/health")[0] == 200


def test_update_needs_a_credential_with_update_scope(served: Served) -> None:
    before = sorted(map(str, served.map._backend.quads()))
    update = b"DELETE WHERE { ?o a <https://w3id.org/artimap#Drawer> ; ?p ?v }"
    base = served.url + "/update"
    ctype = {"Content-Type": "application/sparql-update"}
    status, _, body = request(base, data=update, headers=ctype)
    assert (status, _error(status, body)) == (401, "unauthorised")
    status, _, body = request(
        base, data=update, headers={**ctype, "Authorization": "Bearer nope-nope-nope"}
    )
    assert (status, _error(status, body)) == (403, "forbidden")
    status, _, body = request(
        base, data=update, headers={**ctype, "Authorization": f"Bearer {READ_TOKEN}"}
    )
    assert (status, _error(status, body)) == (403, "forbidden")
    status, _, body = request(base, data=update, headers={**ctype, "Authorization": "Basic abc"})
    assert status == 401
    assert sorted(map(str, served.map._backend.quads())) == before
    assert served.drawers() == N_DRAWERS


def test_update_is_shacl_checked_and_rejection_changes_nothing(served: Served) -> None:
    auth = {"Content-Type": "application/sparql-update", "Authorization": f"Bearer {TOKEN}"}
    before = served.drawers()
    # a drawer whose front pose has a non-unit quaternion violates the pose shape
    pose = object_iri(1) + "/pose"
    bad = (
        f"DELETE {{ <{pose}> <https://w3id.org/artimap#qw> ?w }} "
        f'INSERT {{ <{pose}> <https://w3id.org/artimap#qw> "7.0"^^<http://www.w3.org/2001/XMLSchema#double> }} '
        f"WHERE {{ <{pose}> <https://w3id.org/artimap#qw> ?w }}"
    )
    quads_before = sorted(map(str, served.map._backend.quads()))
    status, _, body = request(served.url + "/update", data=bad.encode(), headers=auth)
    assert (status, _error(status, body)) == (422, "shape_violation"), body
    assert sorted(map(str, served.map._backend.quads())) == quads_before
    status, _, body = request(served.url + "/update", data=b"INSERT DATA { oops", headers=auth)
    assert (status, _error(status, body)) == (400, "malformed_query")
    form = urllib.parse.urlencode(
        {
            "update": f'INSERT DATA {{ <{object_iri(2)}> <http://www.w3.org/2000/01/rdf-schema#comment> "ok" }}'
        }
    ).encode()
    status, _, _ = request(
        served.url + "/update",
        data=form,
        headers={
            "Content-Type": "application/x-www-form-urlencoded",
            "Authorization": f"Bearer {TOKEN}",
        },
    )
    assert status == 204
    assert served.drawers() == before


def test_query_time_limit_stops_a_streaming_query() -> None:
    smap = SemanticMap.open("memory:")
    engine = SparqlEngine(smap, limits=Limits(query_timeout_s=0.2, max_results=10**8))
    try:
        with pytest.raises(ServiceError) as err:
            engine.run("SELECT ?a ?d WHERE { GRAPH ?g { ?a ?b ?c . ?d ?e ?f } }")
        assert err.value.code == "timeout" and err.value.status == 503
        # the engine is free again at once: the evaluation stopped at the deadline
        res = engine.run("ASK { GRAPH ?g { ?s ?p ?o } }")
        assert res.boolean is True
    finally:
        engine.close()
        smap.close()


def test_accept_negotiation_and_formats(served: Served) -> None:
    q = urllib.parse.quote("SELECT ?o WHERE { ?o a <https://w3id.org/artimap#Drawer> } LIMIT 2")
    url = served.url + "/sparql?query=" + q
    for accept, expect in [
        ("*/*", "application/sparql-results+json"),
        ("application/json", "application/sparql-results+json"),
        ("text/csv;q=0.5, application/sparql-results+xml", "application/sparql-results+xml"),
        ("text/*", "text/csv"),
    ]:
        status, ctype, _ = request(url, headers={"Accept": accept})
        assert status == 200 and ctype.startswith(expect), accept
    g = urllib.parse.quote("DESCRIBE <" + object_iri(3) + ">")
    status, ctype, body = request(
        served.url + "/sparql?query=" + g, headers={"Accept": "application/n-triples"}
    )
    assert status == 200 and ctype.startswith("application/n-triples")
    assert body.decode().count(object_iri(3) + ">") >= 3


def test_tsv_and_csv_escape_terms(served: Served, tmp_path: Path) -> None:
    q = 'SELECT ?a ?b WHERE { BIND("x,\\"y\\"" AS ?a) BIND("t\\tz"@en AS ?b) }'
    status, _, body = request(
        served.url + "/sparql?query=" + urllib.parse.quote(q), headers={"Accept": "text/csv"}
    )
    assert status == 200 and body.decode().splitlines()[1] == '"x,""y""",t\tz'
    status, _, body = request(
        served.url + "/sparql?query=" + urllib.parse.quote(q),
        headers={"Accept": "text/tab-separated-values"},
    )
    assert body.decode().splitlines()[1] == '"x,\\"y\\""\t"t\\tz"@en'
