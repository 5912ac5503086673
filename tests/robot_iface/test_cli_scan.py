"""``artimap scan``: a simulated kitchen scanned into the map, replacing its spec prior.

One scan of kitchen1 (module fixture, about 20 s); the error cases fail before any
simulator is built.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from knowledge import SemanticMap
from robot_iface._cli_scan import _print_lines, run_scan
from robot_iface.cli import build_parser, main
from robot_iface.service._sim import DATA, entity_safe, write_sim_prior
from robot_iface.sim import SimConfig, SimRobot

pytestmark = pytest.mark.sim

KITCHEN_IRI = str(DATA[entity_safe("kitchen1")])


@pytest.fixture(scope="module")
def scanned() -> tuple[int, dict[str, Any], str, SemanticMap, set[str]]:
    smap = SemanticMap.open("memory:")
    with SimRobot(SimConfig(kitchen="kitchen1", seed=0)) as sim:
        assert write_sim_prior(smap, sim.world.prior_map(), kitchen="kitchen1") == 6
    spec = {o.iri for o in smap.list_objects(kitchen=KITCHEN_IRI)}
    args = build_parser().parse_args(
        ["scan", "--sim", "kitchen1", "--map", "memory:", "--replace-prior", "--json"]
    )
    assert args.handler is run_scan
    # capsys is function scoped: redirect by hand
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = run_scan(args, smap=smap)
    return code, json.loads(out.getvalue()), err.getvalue(), smap, spec


def test_scan_writes_objects_and_handles_and_replaces_the_spec_prior(
    scanned: tuple[int, dict[str, Any], str, SemanticMap, set[str]],
) -> None:
    code, payload, err, smap, spec = scanned
    assert code == 0
    # progress per frame on stderr (4 head targets + 2 looking beside the upper run)
    assert payload["frames"] >= 4
    for k in range(1, payload["frames"] + 1):
        assert f"frame {k} captured" in err
    assert payload["kitchen_iri"] == KITCHEN_IRI and payload["written"]
    assert set(payload["removed"]) == spec
    left = {o.iri for o in smap.list_objects(kitchen=KITCHEN_IRI)}
    # the map's objects are the scanned ones only: the spec prior is gone
    assert left == {o["iri"] for o in payload["objects"]}
    assert not left & spec
    assert len(left) >= 5 and len(payload["fronts"]) >= 5
    assert smap.validate() == []


def test_the_json_output_matches_the_map(
    scanned: tuple[int, dict[str, Any], str, SemanticMap, set[str]],
) -> None:
    _, payload, _, smap, _ = scanned
    for o in payload["objects"]:
        assert o["iri"].startswith(KITCHEN_IRI + "/scan/object")
        rec = smap.get_object(o["iri"])
        assert rec.kind == o["kind"] and rec.label == o["label"]
        assert rec.pose is not None and rec.size is not None
        assert np.allclose(rec.pose.position, o["position"], atol=1e-4)
        assert np.allclose(rec.size, o["size"], atol=1e-4)
        h = smap.handle_of(o["iri"])
        assert h.iri == o["handle"]["iri"] and h.kind == o["handle"]["kind"]
        assert h.specular == o["handle"]["specular"]
        assert h.pose is not None
        assert np.allclose(h.pose.position, o["handle"]["position"], atol=1e-4)
        assert h.length is not None
        assert abs(h.length - o["handle"]["length"]) <= 1e-4
    for f in payload["fronts"]:
        assert f["width"] > 0 and f["height"] > 0
        assert abs(np.linalg.norm(f["normal"]) - 1.0) < 1e-3


def test_the_text_output_has_a_line_per_front_and_object_and_a_summary(
    scanned: tuple[int, dict[str, Any], str, SemanticMap, set[str]],
    capsys: pytest.CaptureFixture[str],
) -> None:
    _, payload, _, _, _ = scanned
    _print_lines(payload)
    lines = capsys.readouterr().out.splitlines()
    assert sum(line.startswith("front ") for line in lines) == len(payload["fronts"])
    assert sum(line.startswith("object ") for line in lines) == len(payload["objects"])
    assert lines[-1].startswith(f"kitchen1: {payload['frames']} frames")
    assert f"{len(payload['objects'])} objects with handles written" in lines[-1]
    assert "6 spec-written objects removed" in lines[-1]


def test_an_unknown_kitchen_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["scan", "--sim", "no_such_kitchen", "--map", "memory:", "--json"])
    cap = capsys.readouterr()
    assert code == 2 and cap.out == ""
    assert "artimap scan: error:" in cap.err
    assert "'no_such_kitchen' is neither a shipped kitchen" in cap.err


def test_a_store_held_by_another_process_is_named_and_left_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    store = tmp_path / "store"
    with SemanticMap.open(str(store)) as held:  # as `artimap serve --map STORE` holds it
        code = main(["scan", "--sim", "kitchen1", "--map", str(store)])
        assert held.list_objects() == []
    cap = capsys.readouterr()
    assert code == 2 and cap.out == ""
    assert "is in use by another process" in cap.err and "artimap serve" in cap.err


def test_a_scan_without_handles_exits_1_and_keeps_the_prior(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import robot_iface.skills._scan as scan_module

    store = str(tmp_path / "store")
    with SemanticMap.open(store) as smap, SimRobot(SimConfig(kitchen="kitchen1")) as sim:
        write_sim_prior(smap, sim.world.prior_map(), kitchen="kitchen1")
        spec = {o.iri for o in smap.list_objects(kitchen=KITCHEN_IRI)}
    # a room where nothing is found (the frames are not looked at)
    empty = SimpleNamespace(objects=(), frames=(), fronts=())
    monkeypatch.setattr(scan_module, "scan_room", lambda *a, **k: empty)
    code = main(["scan", "--sim", "kitchen1", "--map", store, "--replace-prior"])
    cap = capsys.readouterr()
    assert code == 1
    assert "no handle found in kitchen1: nothing written, the map is unchanged" in cap.err
    assert "0 objects with handles found, nothing written" in cap.out
    # the store was closed by the command, and the spec prior is still there
    with SemanticMap.open(store) as smap:
        assert {o.iri for o in smap.list_objects(kitchen=KITCHEN_IRI)} == spec
