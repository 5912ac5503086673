"""Door features keep the sides of the front that were not seen when taught."""

from __future__ import annotations

from pathlib import Path

import pytest

from articulation.errors import InvalidInputError, ShapeViolationError
from knowledge import DoorFeaturesRecord, SemanticMap
from tests.knowledge.conftest import EX, door, snapshot


@pytest.mark.parametrize("store", ["memory:", "embedded"])
def test_hidden_sides_round_trip(store: str, tmp_path: Path) -> None:
    spec = "memory:" if store == "memory:" else str(tmp_path / "map")
    with SemanticMap.open(spec) as smap:
        smap.add(door())
        smap.add(DoorFeaturesRecord(EX + "door1", 0.56, 0.6, 0.58, 0.24, 0.05, ("bottom", "left")))
        got = smap.door_features(EX + "door1")
        assert got is not None and got.hidden_sides == ("bottom", "left")
    if store != "memory:":  # and after a restart
        with SemanticMap.open(spec) as smap:
            got = smap.door_features(EX + "door1")
            assert got is not None and got.hidden_sides == ("bottom", "left")


def test_features_without_hidden_sides_read_as_none_hidden(smap: SemanticMap) -> None:
    smap.add(door(), DoorFeaturesRecord(EX + "door1", 0.7, 0.5, 1.2, 0.2, -0.1))
    got = smap.door_features(EX + "door1")
    assert got is not None and got.hidden_sides == ()


def test_hidden_sides_are_sorted_and_checked() -> None:
    rec = DoorFeaturesRecord(EX + "d", 0.7, 0.5, 1.2, 0.2, -0.1, ["top", "bottom", "top"])
    assert rec.hidden_sides == ("bottom", "top")
    with pytest.raises(InvalidInputError, match="hidden_sides must be among"):
        DoorFeaturesRecord(EX + "d", 0.7, 0.5, 1.2, 0.2, -0.1, ("below",))
    with pytest.raises(InvalidInputError, match="sequence of side names"):
        DoorFeaturesRecord(EX + "d", 0.7, 0.5, 1.2, 0.2, -0.1, "bottom")  # type: ignore[arg-type]


def test_an_update_with_a_bad_hidden_side_breaks_the_shapes_and_changes_nothing(
    smap: SemanticMap,
) -> None:
    smap.add(door(), DoorFeaturesRecord(EX + "door1", 0.7, 0.5, 1.2, 0.2, -0.1))
    before = snapshot(smap)
    with pytest.raises(ShapeViolationError, match="hidden side"):
        smap.sparql_update(
            "PREFIX am: <https://w3id.org/artimap#> INSERT { ?f am:hiddenSide 'below' } "
            f"WHERE {{ <{EX}door1> am:hasDoorFeatures ?f }}"
        )
    assert snapshot(smap) == before
