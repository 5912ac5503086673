"""Property tests: record -> RDF -> record is exact; Turtle helpers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rdflib import Graph, Literal, URIRef

from articulation import Pose
from knowledge import (
    ArticulatedObjectRecord,
    HandleRecord,
    SemanticMap,
    parse_rdf_file,
    to_turtle,
)
from tests.strategies import poses

EX = "https://example.org/prop/"
SMAP = SemanticMap.open("memory:")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    pose=poses(),
    handle_pose=poses(),
    size=st.lists(st.floats(0.01, 3.0), min_size=3, max_size=3),
    specular=st.booleans(),
)
def test_object_and_handle_round_trip_exactly(
    pose: Pose, handle_pose: Pose, size: list[float], specular: bool
) -> None:
    obj = EX + "object"
    SMAP.put(
        ArticulatedObjectRecord(obj, "oven", EX + "kitchen", pose, np.array(size)),
        HandleRecord(obj + "/handle", obj, "knob", handle_pose, specular=specular, length=0.1),
    )
    got = SMAP.get_object(obj)
    assert got.pose is not None and got.size is not None
    # xsd:double literals round-trip the floats bit for bit; Pose renormalises the
    # quaternion it reads, which may move the last bit
    assert np.array_equal(got.pose.position, pose.position)
    assert np.allclose(got.pose.quaternion, pose.quaternion, rtol=0.0, atol=1e-15)
    assert np.array_equal(got.size, size)
    h = SMAP.handle_of(obj)
    assert h.pose is not None and np.array_equal(h.pose.position, handle_pose.position)
    assert np.allclose(h.pose.quaternion, handle_pose.quaternion, rtol=0.0, atol=1e-15)
    assert h.specular is specular


def test_to_turtle_and_parse_rdf_file_round_trip(tmp_path: Path) -> None:
    g = Graph()
    g.add((URIRef(EX + "s"), URIRef(EX + "p"), Literal(0.1 + 0.2)))
    g.add((URIRef(EX + "s"), URIRef(EX + "q"), Literal('text with "quotes"')))
    path = tmp_path / "g.ttl"
    path.write_bytes(to_turtle(g))
    back = parse_rdf_file(path)
    assert set(back) == set(g)
