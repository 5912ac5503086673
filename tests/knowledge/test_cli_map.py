"""``artimap map ...`` and ``artimap query``: outputs, exit codes, and nothing changed on errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rdflib import Graph

from knowledge import SemanticMap
from robot_iface.cli import main
from tests.knowledge.conftest import EX, door, drawer, handle, snapshot

KNOWROB_MAP = "knowrob_maps/ias_semantic_map.owl"


@pytest.fixture
def store(tmp_path: Path) -> str:
    path = str(tmp_path / "map")
    assert main(["map", "init", "--map", path]) == 0
    with SemanticMap.open(path, create=False) as smap:
        smap.add(drawer(), door(), handle(EX + "door1"))
    return path


def test_init_and_stats(store: str, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert main(["map", "init", "--map", store]) == 0  # idempotent
    assert "map ready" in capsys.readouterr().out
    assert main(["map", "stats", "--json", "--map", store]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["objects"] == 2 and stats["handles"] == 1
    assert main(["map", "stats", "--map", store]) == 0
    assert "objects_by_kind: CabinetDoor 1, Drawer 1" in capsys.readouterr().out


def test_query_formats(store: str, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    q = "SELECT ?o WHERE { ?o a <https://w3id.org/artimap#ArticulatedObject> } ORDER BY ?o"
    assert main(["query", q, "--map", store]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["head"]["vars"] == ["o"]
    assert [b["o"]["value"] for b in data["results"]["bindings"]] == [EX + "door1", EX + "drawer1"]
    assert main(["query", q, "--format", "csv", "--map", store]) == 0
    assert capsys.readouterr().out == f"o\r\n{EX}door1\r\n{EX}drawer1\r\n"
    assert main(["query", q, "--format", "table", "--map", store]) == 0
    out = capsys.readouterr().out
    assert EX + "drawer1" in out and "(2 rows)" in out
    assert main(["query", "ASK { ?s ?p ?o }", "--map", store]) == 0
    assert json.loads(capsys.readouterr().out) == {"head": {}, "boolean": True}
    assert main(["query", "CONSTRUCT { ?o a ?k } WHERE { ?o a ?k } LIMIT 1", "--map", store]) == 0
    assert len(Graph().parse(data=capsys.readouterr().out, format="turtle")) == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["query", "SELECT ?x WHERE { ?x a }"],
        ["query", "INSERT DATA { <a:b> <a:c> <a:d> }"],
        ["map", "import", "{bad}"],
        ["map", "import", "{good}", "{bad}"],
        ["map", "import", "{missing}"],
        ["map", "import", "{unknown_suffix}"],
    ],
)
def test_errors_are_one_line_exit_2_and_change_nothing(
    store: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    bad = tmp_path / "bad.ttl"
    bad.write_text("@prefix ex: <http://e/> . ex:a ex:b", encoding="utf-8")
    good = tmp_path / "good.ttl"
    good.write_text("<http://e/a> <http://e/b> <http://e/c> .", encoding="utf-8")
    unknown = tmp_path / "map.json"
    unknown.write_text("{}", encoding="utf-8")
    names = {
        "{bad}": str(bad),
        "{good}": str(good),
        "{missing}": str(tmp_path / "nope.ttl"),
        "{unknown_suffix}": str(unknown),
    }
    with SemanticMap.open(store, create=False) as smap:
        before = snapshot(smap)
    capsys.readouterr()
    code = main([names.get(a, a) for a in argv] + ["--map", store])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], captured.err
    with SemanticMap.open(store, create=False) as smap:
        assert snapshot(smap) == before


@pytest.mark.parametrize(
    ("store_arg", "message"),
    [
        ("{missing}", "no map"),
        ("ftp://example.org/x", "unknown store"),
        ("memory:", "no artimap map"),
    ],
)
def test_store_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], store_arg: str, message: str
) -> None:
    store = store_arg.replace("{missing}", str(tmp_path / "absent"))
    assert main(["query", "ASK {}", "--map", store]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "absent").exists()


def test_import_export_validate(
    store: str, tmp_path: Path, shared_data: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main(["map", "import", str(shared_data / KNOWROB_MAP), "--map", store]) == 0
    out = capsys.readouterr().out
    assert "KnowRob map: 21 objects, 19 handles, 14 models" in out
    assert main(["map", "validate", "--map", store]) == 0
    assert "conforms" in capsys.readouterr().out
    out_file = tmp_path / "export.ttl"
    assert main(["map", "export", str(out_file), "--map", store]) == 0
    fresh = str(tmp_path / "fresh")
    assert main(["map", "init", "--map", fresh]) == 0
    assert main(["map", "import", str(out_file), "--map", fresh]) == 0
    assert main(["map", "stats", "--json", "--map", fresh]) == 0
    stats = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert stats["objects"] == 23 and stats["handles"] == 20 and stats["models"] == 14


def test_validate_reports_violations(store: str, capsys: pytest.CaptureFixture[str]) -> None:
    # break the map behind the guard's back, as another tool writing the store could
    with SemanticMap.open(store, create=False) as smap:
        smap._backend.update(  # type: ignore[attr-defined]
            "DELETE WHERE { <" + EX + "drawer1> <https://w3id.org/artimap#width> ?w }"
        )
    capsys.readouterr()
    assert main(["map", "validate", "--map", store]) == 1
    captured = capsys.readouterr()
    assert "ObjectStrictShape" in captured.out and EX + "drawer1" in captured.out
    # progress of the phases goes to stderr, not into the report
    assert "validate [" in captured.err and "validate [" not in captured.out
