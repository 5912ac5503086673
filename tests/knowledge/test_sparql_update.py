"""DELETE/INSERT ... WHERE updates run on the affected data only, with the staging path's effect."""

from __future__ import annotations

import pytest

from articulation.errors import InvalidInputError, ShapeViolationError
from knowledge import SemanticMap
from tests.knowledge.conftest import (
    EX,
    door,
    drawer,
    episode,
    handle,
    prismatic,
    revolute,
    snapshot,
)

PREFIX = "PREFIX am: <https://w3id.org/artimap#>\n"
UPDATES = [
    PREFIX + "DELETE { ?h am:handleLength ?l } INSERT { ?h am:handleLength 0.25e0 } "
    "WHERE { ?h am:handleLength ?l }",
    PREFIX
    + "INSERT { ?o am:label 'seen' } WHERE { ?o a am:CabinetDoor FILTER NOT EXISTS { ?o am:label ?x } }",
    PREFIX + "DELETE WHERE { ?o am:label ?l }",
    PREFIX + "DELETE { ?m am:radius ?r } INSERT { ?m am:radius ?r2 } "
    "WHERE { ?m am:radius ?r BIND (?r * 2 AS ?r2) }",
    PREFIX + '# a comment with { braces\nINSERT { ?e am:note "}" } WHERE { ?e a am:Episode }',
]


def _map() -> SemanticMap:
    m = SemanticMap.open("memory:")
    d, c = EX + "drawer1", EX + "door1"
    m.put(drawer(), handle(d), prismatic(d), door(), handle(c, "knob"), revolute(c), robot="r1")
    m.put(episode(d, 1))
    return m


def _content(m: SemanticMap) -> set[tuple[str, str, str]]:
    """The map's default graph without provenance (write nodes differ between runs)."""
    return {
        (str(s), str(p), str(o))
        for s, p, o, g in m._backend.quads()
        if g is None and "wasGeneratedBy" not in str(p) and "/data/write/" not in str(s)
    }


@pytest.mark.parametrize("update", UPDATES)
def test_where_update_matches_the_staging_path_without_copying_the_map(
    update: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import knowledge._map as kmap

    with _map() as staged, _map() as fast:
        monkeypatch.setattr(kmap, "_modify_as_constructs", lambda _s: None)
        staged.sparql_update(update)
        monkeypatch.undo()

        def no_copy() -> None:
            raise AssertionError("the whole store was read")

        monkeypatch.setattr(fast._backend, "quads", no_copy)
        fast.sparql_update(update)
        monkeypatch.undo()
        assert _content(fast) == _content(staged)
        assert _content(fast) != _content(_map())  # the update changed something
        assert fast.validate() == []


def test_rejected_where_update_changes_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    with _map() as m:
        before = snapshot(m)

        def no_copy() -> None:
            raise AssertionError("the whole store was read")

        monkeypatch.setattr(m._backend, "quads", no_copy)
        with pytest.raises(ShapeViolationError, match="RevoluteCommonShape"):
            m.sparql_update(
                PREFIX + "DELETE { ?m am:radius ?r } INSERT { ?m am:radius -1.0 } "
                "WHERE { ?m am:radius ?r }"
            )
        monkeypatch.undo()
        assert snapshot(m) == before


def test_other_update_forms_still_work_by_staging() -> None:
    with _map() as m:
        m.sparql_update(
            PREFIX + "INSERT { GRAPH <urn:g> { ?o a am:Drawer } } WHERE { ?o a am:Drawer } ;"
            " DELETE WHERE { GRAPH <urn:g> { ?o a am:Drawer } }"
        )
        assert m.validate() == []
        with pytest.raises(InvalidInputError):
            m.sparql_update(PREFIX + "DELETE { ?s ?p } WHERE { ?s ?p ?o }")
