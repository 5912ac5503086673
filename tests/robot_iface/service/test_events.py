"""Map-change events name the object and what happened to it."""

from __future__ import annotations

from datetime import UTC, datetime

import numpy as np

from knowledge import EpisodeRecord, ModelRecord, PrismaticParameters, SemanticMap
from robot_iface.service import classify_changes, watch_map
from tests.robot_iface.service.helpers import fill_map, object_iri


def test_writes_become_events_with_their_object() -> None:
    smap = SemanticMap.open("memory:")
    events: list[dict] = []
    watch_map(smap, events.extend)
    fill_map(smap, 1)
    obj = object_iri(0)
    assert {(e["event"], e["object"]) for e in events} == {
        ("object_written", obj),
        ("handle_written", obj),
    }
    events.clear()
    smap.put(
        ModelRecord(
            obj + "/model",
            obj,
            "prismatic",
            PrismaticParameters(np.zeros(3), np.array([1.0, 0.0, 0.0])),
            (0.0, 0.4),
            "learned",
        )
    )
    assert ("model_learned", obj) in {(e["event"], e["object"]) for e in events}
    events.clear()
    now = datetime.now(UTC)
    smap.add(EpisodeRecord(obj + "/ep1", obj, "open", "r1", now, now, "succeeded"))
    assert [(e["event"], e["object"]) for e in events] == [("episode_recorded", obj)]
    # nodes artimap does not know give one map_changed event
    assert [e["event"] for e in classify_changes(smap, [])] == ["map_changed"]
    smap.close()
