"""The in-memory episode index answers exactly what the named SPARQL queries answer."""

from __future__ import annotations

from datetime import timedelta

import numpy as np
import pytest
from rdflib import URIRef

from articulation.errors import ShapeViolationError
from knowledge import EpisodeRecord, SemanticMap
from knowledge import _queries as Q
from tests.knowledge.conftest import EX, KITCHEN, T0, drawer, handle

KITCHEN2 = EX + "kitchen2"
ACTIONS = ["explore", "open", "close", "teach", "traverse", "clean"]
MODES = ["grasp_failed", "locked", "blocked", None]


def _sparql_never(smap: SemanticMap, kitchen: str | None) -> list[str]:
    if kitchen is None:
        res = smap.query(Q.NEVER_OPENED)
    else:
        res = smap.query(Q.NEVER_OPENED_IN_KITCHEN, {"kitchen": URIRef(kitchen)})
    assert isinstance(res, dict)
    return sorted({r["object"]["value"] for r in res["results"]["bindings"]})


def _sparql_failed(smap: SemanticMap, kitchen: str | None) -> list[tuple[str, str, str | None]]:
    if kitchen is None:
        res = smap.query(Q.LAST_ATTEMPT_FAILED)
    else:
        res = smap.query(Q.LAST_ATTEMPT_FAILED_IN_KITCHEN, {"kitchen": URIRef(kitchen)})
    assert isinstance(res, dict)
    rows = sorted(
        res["results"]["bindings"], key=lambda r: (r["object"]["value"], r["episode"]["value"])
    )
    out, seen = [], set()
    for r in rows:
        if r["object"]["value"] in seen:
            continue
        seen.add(r["object"]["value"])
        mode = r.get("mode", {}).get("value")
        out.append((r["object"]["value"], r["episode"]["value"], mode and mode.rsplit("#", 1)[1]))
    return out


_MODE_IRI = {
    "grasp_failed": "GraspFailed",
    "locked": "Locked",
    "blocked": "Blocked",
    "timeout": "Timeout",
}


def _index_failed(smap: SemanticMap, kitchen: str | None) -> list[tuple[str, str, str | None]]:
    return [
        (f.object, f.episode, None if f.failure_mode is None else _MODE_IRI[f.failure_mode])
        for f in smap.objects_last_failed(kitchen=kitchen)
    ]


def _agree(smap: SemanticMap) -> None:
    for k in (None, KITCHEN, KITCHEN2, EX + "nowhere"):
        assert smap.objects_never_opened(kitchen=k) == _sparql_never(smap, k), k
        assert _index_failed(smap, k) == _sparql_failed(smap, k), k


def _episode(rng: np.random.Generator, n: int, targets: list[str]) -> EpisodeRecord:
    outcome = str(rng.choice(["succeeded", "failed", "cancelled"]))
    start = T0 + timedelta(minutes=int(rng.integers(0, 6)))  # ties are frequent
    return EpisodeRecord(
        f"{EX}episode/{n}",
        str(rng.choice(targets)),
        str(rng.choice(ACTIONS)),  # type: ignore[arg-type]
        "r1",
        start,
        start + timedelta(seconds=30),
        outcome,  # type: ignore[arg-type]
        (MODES[int(rng.integers(0, len(MODES)))] or "timeout") if outcome == "failed" else None,  # type: ignore[arg-type]
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_index_agrees_with_sparql_through_random_writes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    with SemanticMap.open("memory:") as smap:
        objs = []
        for i in range(12):
            rec = drawer(f"d{i}", x=float(i))
            if i % 3 == 0:  # a second kitchen
                rec = type(rec)(rec.iri, rec.kind, KITCHEN2, rec.pose, rec.size, label=rec.label)
            smap.add(rec, handle(rec.iri))
            objs.append(rec.iri)
        targets = [*objs, objs[0] + "/handle", objs[1] + "/handle"]
        smap.add(*(_episode(rng, n, targets) for n in range(10)))
        _agree(smap)  # built from the store
        for n in range(10, 60):
            step = int(rng.integers(0, 5))
            if step <= 2:  # new episodes, in batches
                smap.put(*(_episode(rng, n * 10 + j, targets) for j in range(1 + step)))
            elif step == 3:  # an episode rewritten (outcome, target and time change)
                old = f"{EX}episode/{int(rng.integers(0, 10))}"
                e = _episode(rng, 0, targets)
                smap.put(
                    EpisodeRecord(
                        old, e.object, e.action, "r1", e.start, e.end, e.outcome, e.failure_mode
                    )
                )
            else:  # an object removed with its episodes, then added again
                gone = str(rng.choice(objs[2:]))
                smap.remove(gone)
                smap.add(drawer(gone.rsplit("/", 1)[1]), handle(gone))
            _agree(smap)


def test_a_rejected_write_leaves_the_index_as_it_was(smap: SemanticMap) -> None:
    smap.add(drawer(), handle(EX + "drawer1"))
    assert smap.objects_never_opened() == [EX + "drawer1"]
    with pytest.raises(ShapeViolationError):
        smap.sparql_update(
            f"INSERT DATA {{ <{EX}e1> a <https://w3id.org/artimap#Episode> ; "
            f"<https://w3id.org/artimap#actedOn> <{EX}drawer1> ; "
            "<https://w3id.org/artimap#outcome> <https://w3id.org/artimap#Succeeded> ; "
            "<https://w3id.org/artimap#action> <https://w3id.org/artimap#Open> }"
        )
    assert smap.objects_never_opened() == [EX + "drawer1"]
    _agree(smap)
    # a valid SPARQL update is seen by the index
    ep = EpisodeRecord(
        EX + "e2", EX + "drawer1", "open", "r1", T0, T0 + timedelta(seconds=5), "succeeded"
    )
    smap.put(ep)
    assert smap.objects_never_opened() == []
    smap.sparql_update(
        f"DELETE WHERE {{ <{EX}e2> <https://w3id.org/artimap#outcome> ?o }} ; "
        f"INSERT DATA {{ <{EX}e2> <https://w3id.org/artimap#outcome> "
        "<https://w3id.org/artimap#Cancelled> }"
    )
    assert smap.objects_never_opened() == [EX + "drawer1"]
    _agree(smap)
