"""Door facts in the map: written on the room-door node by ``record_door_result``, checked
by the SHACL shapes, read back with SPARQL."""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np
import pytest
from rdflib import URIRef

from articulation import Pose
from articulation.errors import InvalidInputError, ShapeViolationError
from knowledge import SemanticMap
from robot_iface.skills._door_tasks import door_facts_of, record_door_result, write_door_facts
from robot_iface.skills._doors import DoorResult, DoorSurface
from robot_iface.skills._failure import FailureMode, SkillOutcome

DOOR = "https://w3id.org/artimap/data/rooms1/door_push_right"
START = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)


def _surface() -> DoorSurface:
    return DoorSurface(np.array([2.98, 3.0, 1.2]), np.array([-1.0, 0.0, 0.0]), 0.001, 500)


def _result(**kw: object) -> DoorResult:
    values: dict[str, object] = {
        "outcome": SkillOutcome.SUCCEEDED,
        "failure_mode": None,
        "phase": "done",
        "lever_direction": "clockwise",
        "pushable": True,
        "opens": "push",
        "hinge": "right",
        "doorway_width_m": 0.905,
        "X_world_handle": Pose(np.array([2.92, 3.33, 1.0])),
        "surface": _surface(),
        "traversed": True,
    }
    values.update(kw)
    return DoorResult(**values)  # type: ignore[arg-type]


QUERY = """PREFIX am: <https://w3id.org/artimap#>
SELECT ?door ?lever ?hinge ?side ?locked ?width WHERE {
  ?door a am:RoomDoor ; am:leverDirection ?lever ; am:hingeSide ?hinge ;
        am:lockedSeen ?locked ; am:doorwayWidth ?width .
  OPTIONAL { ?door am:openingSide ?side }
} ORDER BY ?door"""


def test_facts_are_written_on_the_door_and_read_back_by_sparql() -> None:
    with SemanticMap.open("memory:") as smap:
        record_door_result(smap, DOOR, _result(), robot_id="r1", start=START)
        rows = smap.query(QUERY)
        assert isinstance(rows, dict)
        (row,) = rows["results"]["bindings"]
        am = "https://w3id.org/artimap#"
        assert row["door"]["value"] == DOOR
        assert row["lever"]["value"] == am + "Clockwise"
        assert row["hinge"]["value"] == am + "RightHinge"
        assert row["side"]["value"] == am + "PushSide"
        assert row["locked"]["value"] == "false"
        assert float(row["width"]["value"]) == pytest.approx(0.905)
        facts = door_facts_of(smap, DOOR)
        assert (facts.lever_direction, facts.hinge, facts.opens) == ("clockwise", "right", "push")
        assert facts.locked_seen is False and facts.seen_at == START
        assert smap.validate() == []


def test_a_later_attempt_replaces_what_it_learned_and_keeps_the_rest() -> None:
    with SemanticMap.open("memory:") as smap:
        record_door_result(smap, DOOR, _result(), robot_id="r1", start=START)
        later = datetime(2026, 1, 3, tzinfo=UTC)
        locked = _result(
            outcome=SkillOutcome.FAILED,
            failure_mode=FailureMode.LOCKED,
            phase="probe",
            lever_direction=None,
            pushable=None,
            opens=None,
            locked=True,
            doorway_width_m=0.9,
        )
        record_door_result(smap, DOOR, locked, robot_id="r1", start=later)
        facts = door_facts_of(smap, DOOR)
        assert facts.locked_seen is True and facts.seen_at == later
        assert facts.doorway_width_m == pytest.approx(0.9)
        # not learned this time: the earlier values stay
        assert (facts.lever_direction, facts.hinge, facts.opens) == ("clockwise", "right", "push")
        counts = smap.query(
            "PREFIX am: <https://w3id.org/artimap#> "
            "SELECT ?door (COUNT(?v) AS ?n) WHERE { ?door am:lockedSeen ?v } GROUP BY ?door",
            {"door": URIRef(DOOR)},
        )
        assert isinstance(counts, dict)
        assert counts["results"]["bindings"][0]["n"]["value"] == "1"


def test_unknown_door_has_no_facts() -> None:
    with SemanticMap.open("memory:") as smap:
        facts = door_facts_of(smap, DOOR)
        assert facts.lever_direction is None and facts.locked_seen is None


def test_a_bad_iri_is_refused_before_any_query_text_is_built() -> None:
    with SemanticMap.open("memory:") as smap, pytest.raises(InvalidInputError, match="IRI"):
        write_door_facts(smap, "x> } ; DROP ALL ; <y", _result(), seen_at=START, robot_id="r1")


def test_shapes_refuse_a_second_lever_direction_and_a_wrong_value() -> None:
    with SemanticMap.open("memory:") as smap:
        record_door_result(smap, DOOR, _result(), robot_id="r1", start=START)
        for bad in ("am:leverDirection am:CounterClockwise", "am:hingeSide am:Clockwise"):
            with pytest.raises(ShapeViolationError):
                smap.sparql_update(
                    f"PREFIX am: <https://w3id.org/artimap#> INSERT DATA {{ <{DOOR}> {bad} }}"
                )
        facts = door_facts_of(smap, DOOR)
        assert (facts.lever_direction, facts.hinge) == ("clockwise", "right")


def test_door_fact_terms_are_artimap_terms_in_the_maps_ontology() -> None:
    # the terms are in the closed ARTIMAP namespace (a typo raises) and in the ontology
    # graph every map holds
    from knowledge import ARTIMAP

    terms = [
        ARTIMAP.leverDirection, ARTIMAP.hingeSide, ARTIMAP.openingSide, ARTIMAP.lockedSeen,
        ARTIMAP.doorwayWidth, ARTIMAP.doorFactsSeenAt, ARTIMAP.Clockwise,
        ARTIMAP.CounterClockwise, ARTIMAP.LeftHinge, ARTIMAP.RightHinge, ARTIMAP.PushSide,
        ARTIMAP.PullSide,
    ]  # fmt: skip
    with pytest.raises(AttributeError):
        _ = ARTIMAP.leverDirecton
    smap = SemanticMap.open("memory:")
    for term in terms:
        answer = smap.query("ASK { GRAPH ?g { ?term a ?type } }", {"term": term})
        assert isinstance(answer, dict) and answer["boolean"], term
