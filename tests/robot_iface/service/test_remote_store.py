"""The service in front of a remote SPARQL 1.1 store (a real ``oxigraph serve``)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

from knowledge import SemanticMap
from robot_iface.service import Limits, ServeOptions, Service, ServiceConfig, load_config
from tests.robot_iface.service.helpers import TOKEN, fill_map, free_port, write_config

pytestmark = pytest.mark.net

OXIGRAPH = Path(sys.executable).parent / "oxigraph"


def test_serving_a_remote_store(tmp_path: Path) -> None:
    port = free_port()
    proc = subprocess.Popen(
        [str(OXIGRAPH), "serve", "--location", str(tmp_path / "ox"), "--bind", f"127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    store = f"sparql+http://127.0.0.1:{port}/query"
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{port}/query?query=ASK%7B%7D", timeout=1)
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("oxigraph serve did not start") from None
                time.sleep(0.1)
        with SemanticMap.open(store) as smap:
            fill_map(smap, 3)
        cfg = load_config(write_config(tmp_path / "serve.toml"))
        cfg = ServiceConfig(
            credentials=cfg.credentials, limits=Limits(max_results=50, query_timeout_s=5.0)
        )
        options = ServeOptions(map=store, zenoh=False, http="127.0.0.1:0", config=cfg)
        with Service(options) as service:
            assert service.http is not None
            base = service.http.url
            q = "SELECT ?o WHERE { ?o a <https://w3id.org/artimap#Drawer> } ORDER BY ?o"
            body = urllib.request.urlopen(
                base + "/sparql?query=" + urllib.parse.quote(q), timeout=10
            ).read()
            rows = json.loads(body)["results"]["bindings"]
            assert [r["o"]["value"].rsplit("/", 1)[-1] for r in rows] == [
                "drawer0",
                "drawer1",
                "drawer2",
            ]
            # limits hold for a remote store too, and the remote's errors become ours
            for query, status, code in [
                ("SELECT * WHERE { GRAPH ?g { ?s ?p ?o } }", 413, "too_many_results"),
                ("SELECT WHERE {", 400, "malformed_query"),
            ]:
                with pytest.raises(urllib.error.HTTPError) as err:
                    urllib.request.urlopen(
                        base + "/sparql?query=" + urllib.parse.quote(query), timeout=10
                    )
                assert err.value.code == status
                assert json.loads(err.value.read())["error"] == code
            obj = "https://w3id.org/artimap/data/object/drawer0"
            update = (
                f"DELETE {{ <{obj}> <https://w3id.org/artimap#label> ?l }} "
                f'INSERT {{ <{obj}> <https://w3id.org/artimap#label> "remote" }} '
                f"WHERE {{ <{obj}> <https://w3id.org/artimap#label> ?l }}"
            )
            req = urllib.request.Request(
                base + "/update",
                data=update.encode(),
                headers={
                    "Content-Type": "application/sparql-update",
                    "Authorization": f"Bearer {TOKEN}",
                },
            )
            assert urllib.request.urlopen(req, timeout=30).status == 204
        with SemanticMap.open(store) as smap:
            assert smap.get_object(obj).label == "remote"
    finally:
        proc.terminate()
        proc.wait(timeout=10)
