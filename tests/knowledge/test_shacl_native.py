"""The native SHACL evaluator gives pyshacl's verdicts on good and bad maps."""

from __future__ import annotations

import numpy as np
import pytest
from rdflib import RDF, XSD, Graph, Literal, URIRef
from rdflib.namespace import PROV
from rdflib.term import Node

from articulation import Pose
from articulation.errors import ShapeViolationError
from knowledge import (
    ARTIMAP,
    DoorFeaturesRecord,
    PartRecord,
    RigidParameters,
    SemanticMap,
)
from knowledge._shacl import _shapes, native_verdicts, pyshacl_verdicts
from knowledge._shacl_native import native_shapes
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

AM = ARTIMAP
CHECKSUM = "sha256:" + "cd" * 32


def _good_map() -> Graph:
    """A small map with every kind of record artimap writes (the good corpus)."""
    from knowledge import ModelRecord

    with SemanticMap.open("memory:") as m:
        d, c = EX + "drawer1", EX + "door1"
        m.put(drawer(), handle(d), prismatic(d), robot="r1")
        m.put(door(), handle(c, "knob"), revolute(c), robot="r2")
        m.put(
            ModelRecord(
                d + "/model/2", d, "rigid", RigidParameters(Pose((1, 2, 3))), None, "taught"
            )
        )
        m.put(
            PartRecord(EX + "part1", d, "parts/p1.ply", CHECKSUM, 120, (0, 0, 0), (1, 1, 1)),
            DoorFeaturesRecord(c, 0.7, 0.5, 1.2, 0.2, -0.1),
            episode(d, 1),
            episode(c, 2, "failed", "grasp_failed", minutes=3),
        )
        g = Graph()
        for s, p, o, gname in m._backend.quads():
            if gname is None:
                g.add((s, p, o))
    return g


def _mutations(g: Graph, rng: np.random.Generator, n: int) -> list[tuple[str, Graph]]:
    """``n`` seeded single mutations of ``g``: drop, duplicate, retype, re-value triples."""
    triples = sorted(g, key=str)
    nodes = sorted({t[0] for t in triples}, key=str)
    classes = sorted({t[2] for t in triples if t[1] == RDF.type}, key=str)
    bad_values: list[Node] = [
        Literal(-1.0),
        Literal("-0.5", datatype=XSD.double),
        Literal("2.0", datatype=XSD.double),
        Literal("abc", datatype=XSD.double),
        Literal("7", datatype=XSD.integer),
        Literal("-3", datatype=XSD.integer),
        Literal("x"),
        Literal("", datatype=XSD.string),
        Literal("sha256:XYZ"),
        Literal("2020-01-01T00:00:00Z", datatype=XSD.dateTime),
        Literal("2099-01-01T00:00:00", datatype=XSD.dateTime),
        Literal(True),
        URIRef(EX + "nowhere"),
        AM.Learned,
        AM.Failed,
        AM.GraspFailed,
        AM.Clean,
    ]
    out: list[tuple[str, Graph]] = []
    for i in range(n):
        h = Graph()
        for t in triples:
            h.add(t)
        what = int(rng.integers(0, 5))
        s, p, o = triples[int(rng.integers(len(triples)))]
        if what == 0:
            h.remove((s, p, o))
            label = f"drop {p}"
        elif what == 1:
            h.add((s, p, bad_values[int(rng.integers(len(bad_values)))]))
            label = f"add a second {p}"
        elif what == 2:
            h.remove((s, p, o))
            h.add((s, p, bad_values[int(rng.integers(len(bad_values)))]))
            label = f"replace {p}"
        elif what == 3:
            node = nodes[int(rng.integers(len(nodes)))]
            cls = classes[int(rng.integers(len(classes)))]
            h.add((node, RDF.type, cls))
            label = f"add type {cls}"
        else:
            node = nodes[int(rng.integers(len(nodes)))]
            h.add((node, RDF.type, AM.LegacyResource))
            h.remove((node, PROV.wasGeneratedBy, None))
            label = "legacy without provenance"
        out.append((f"{i}: {label}", h))
    return out


def test_the_shapes_are_all_natively_supported() -> None:
    core, _, _ = _shapes()
    assert native_shapes(core).supported


def test_good_map_conforms_for_both() -> None:
    g = _good_map()
    assert native_verdicts(g) == set() == pyshacl_verdicts(g)


def test_native_and_pyshacl_agree_on_mutated_maps() -> None:
    rng = np.random.default_rng(20261212)
    g = _good_map()
    bad = 0
    for label, h in _mutations(g, rng, 60):
        expected = pyshacl_verdicts(h)
        assert native_verdicts(h) == expected, label
        bad += bool(expected)
    assert bad >= 25  # the corpus really holds bad maps


@pytest.mark.parametrize(
    "mutate",
    [
        "negative_radius",
        "min_above_max",
        "second_kind",
        "handle_without_owner",
        "two_owners",
        "bad_checksum",
        "episode_on_unknown",
        "end_before_start",
        "legacy_object_without_pose",
    ],
)
def test_native_and_pyshacl_agree_on_targeted_defects(mutate: str) -> None:
    g = _good_map()
    d, c = URIRef(EX + "drawer1"), URIRef(EX + "door1")
    if mutate == "negative_radius":
        g.set((URIRef(c + "/model/1"), AM.radius, Literal(-0.1)))
    elif mutate == "min_above_max":
        rng_node = g.value(URIRef(d + "/model/1"), AM.hasConfigurationRange)
        g.set((rng_node, AM.configurationMin, Literal(2.0)))  # type: ignore[arg-type]
    elif mutate == "second_kind":
        g.add((d, RDF.type, AM.Oven))
    elif mutate == "handle_without_owner":
        g.remove((d, AM.hasHandle, None))
    elif mutate == "two_owners":
        g.add((c, AM.hasHandle, URIRef(d + "/handle")))
    elif mutate == "bad_checksum":
        g.set((URIRef(EX + "part1"), AM.checksum, Literal("md5:1234")))
    elif mutate == "episode_on_unknown":
        g.set((URIRef(EX + "episode/1"), AM.actedOn, URIRef(EX + "ghost")))
    elif mutate == "end_before_start":
        g.set(
            (
                URIRef(EX + "episode/1"),
                AM.endTime,
                Literal("2000-01-01T00:00:00+00:00", datatype=XSD.dateTime),
            )
        )
    else:
        g.remove((d, AM.hasPose, None))
        g.add((d, RDF.type, AM.LegacyResource))
    expected = pyshacl_verdicts(g)
    if mutate != "legacy_object_without_pose":
        assert expected
    else:
        assert not expected
    assert native_verdicts(g) == expected


def test_whole_map_validate_reports_pyshacl_messages() -> None:
    with SemanticMap.open("memory:") as m:
        d = EX + "drawer1"
        m.put(drawer(), handle(d), prismatic(d))
        before = snapshot(m)
        with pytest.raises(ShapeViolationError, match="RangeShape"):
            m.sparql_update(
                "PREFIX am: <https://w3id.org/artimap#> DELETE { ?r am:configurationMin ?v } "
                "INSERT { ?r am:configurationMin 9.0 } WHERE { ?r am:configurationMin ?v }"
            )
        assert snapshot(m) == before
        # write a defect behind the guard's back, then find it with validate()
        store = m.oxigraph_store
        assert store is not None
        store.update(
            "PREFIX am: <https://w3id.org/artimap#> INSERT DATA { <"
            + d
            + "/model/1/range> am:configurationMin 9.0 }"
        )
        lines: list[str] = []
        found = m.validate(progress=lines.append)
        assert {(r.shape, r.focus) for r in found} == {("ams:RangeShape", d + "/model/1/range")}
        assert any("min <= max" in r.message for r in found)
        assert lines
