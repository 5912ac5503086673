"""Bad input in files and values: trajectory files, kitchen specs, RDF imports, door-feature
recall inputs, SPARQL injection through the map's typed API and the remote store's bound
parameters. Every input is accepted or refused with ``InvalidInputError`` (or the
surface's documented error); a refused write leaves the map unchanged; nothing hangs.
Each test prints how many inputs it tried."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pyoxigraph as ox
import pytest
from hypothesis import given
from hypothesis import strategies as st
from rdflib import Literal, URIRef

from articulation import Pose, load_trajectory
from articulation.errors import InvalidInputError, NotFoundError, ShapeViolationError
from knowledge import ArticulatedObjectRecord, DoorFeaturesRecord, SemanticMap
from knowledge._store import RemoteBackend, check_iri
from mapping import DoorCandidate, DoorFeatures, ScenePlane, recall
from robot_iface.sim import parse_kitchen
from robot_iface.sim._spec import load_kitchen
from tests.fuzz.helpers import INJECTIONS, fingerprint, fuzz, mutated
from tests.robot_iface.service.helpers import KITCHEN, fill_map, object_iri

KITCHENS = Path(__file__).resolve().parents[2] / "robot_iface" / "sim" / "kitchens"

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers().map(str),
    st.sampled_from(["nan", "inf", "-", "1e999", "0x10", "1,5", "", "1.2.3", "１"]),
)
trajectory_lines = st.lists(
    st.lists(numbers, min_size=0, max_size=10).map(" ".join)
    | st.lists(numbers, min_size=0, max_size=8).map(",".join)
    | st.sampled_from(["x,y,z", "t,x,y,z,qx,qy,qz,qw", "# comment", "x,y", "\x00", "\ufeffx,y,z"]),
    max_size=30,
)


def _valid_trajectory(n: int, noise: int) -> list[str]:
    rng = np.random.default_rng(noise)
    pts = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    return [f"{x:.5f} {y:.5f} {z:.5f} 0 0 0 1" for x, y, z in pts]


valid_trajectories = st.builds(_valid_trajectory, st.integers(1, 60), st.integers(0, 99))


def test_fuzz_trajectory_files() -> None:
    tried = [0, 0]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "traj.txt"

        @fuzz(400)
        @given(
            lines=trajectory_lines
            | valid_trajectories
            | valid_trajectories.flatmap(lambda ls: mutated("\n".join(ls)).map(str.splitlines)),
            raw=st.binary(max_size=300),
            use_raw=st.booleans(),
        )
        def check(lines: list[str], raw: bytes, use_raw: bool) -> None:
            tried[0] += 1
            if use_raw:
                path.write_bytes(raw)
            else:
                path.write_text("\n".join(lines), encoding="utf-8", errors="surrogatepass")
            try:
                traj = load_trajectory(path)
            except InvalidInputError as exc:
                assert str(exc)  # a clear message
                return
            tried[1] += 1
            assert traj.ndim == 2 and traj.shape[1] in (3, 7) and np.all(np.isfinite(traj))

        check()
    print(f"fuzz trajectory files: {tried[0]} inputs, {tried[1]} accepted")


def test_fuzz_kitchen_specs() -> None:
    base = (KITCHENS / "kitchen1.toml").read_text(encoding="utf-8")
    tried = [0, 0]
    values = st.sampled_from(
        ["-1.0", "nan", "inf", "1e308", '"x"', "[]", "[1, 2]", "{}", "true", "0", "[0.0, 0.0, 0.0]"]
    )

    @st.composite
    def edited(draw: st.DrawFn) -> str:
        lines = base.splitlines()
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(lines) - 1))
            op = draw(st.sampled_from(["drop", "value", "dup"]))
            if op == "drop":
                del lines[i]
            elif op == "dup":
                lines.insert(i, lines[i])
            elif "=" in lines[i]:
                key = lines[i].split("=", 1)[0]
                lines[i] = f"{key}= {draw(values)}"
        return "\n".join(lines)

    @fuzz(300)
    @given(text=edited() | mutated(base) | st.text(max_size=200))
    def check(text: str) -> None:
        tried[0] += 1
        try:
            spec = parse_kitchen(text, source="fuzz.toml")
        except InvalidInputError as exc:
            assert "fuzz.toml" in str(exc)  # names the source
            return
        tried[1] += 1
        assert spec.name

    check()
    assert load_kitchen("kitchen1").name == "kitchen1"
    print(f"fuzz kitchen specs: {tried[0]} inputs, {tried[1]} accepted")


TURTLE = f"""@prefix am: <https://w3id.org/artimap#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
<{object_iri(9)}> a am:Drawer, am:ArticulatedObject ; am:inKitchen <{KITCHEN}> ;
    rdfs:label "imported" .
<https://example.org/thing> rdfs:label "a foreign thing" ; <https://example.org/p> 3 .
"""


@pytest.fixture(scope="module")
def smap() -> SemanticMap:
    m = SemanticMap.open("memory:")
    fill_map(m, 3)
    return m


def test_fuzz_rdf_imports(smap: SemanticMap, tmp_path: Path) -> None:
    tried = [0, 0]
    suffixes = st.sampled_from([".ttl", ".nt", ".owl", ".rdf", ".xyz"])

    @fuzz(250)
    @given(text=mutated(TURTLE) | st.text(max_size=200), suffix=suffixes)
    def check(text: str, suffix: str) -> None:
        tried[0] += 1
        path = tmp_path / f"in{suffix}"
        path.write_bytes(text.encode("utf-8", "surrogatepass"))
        before = fingerprint(smap)
        try:
            smap.import_file(path)
        except (InvalidInputError, ShapeViolationError) as exc:
            assert str(exc)
            assert fingerprint(smap) == before
            return
        tried[1] += 1
        assert smap.validate() == []

    check()
    print(f"fuzz RDF imports: {tried[0]} inputs, {tried[1]} imported (map valid after each)")


def _candidate() -> DoorCandidate:
    """A 0.9 x 2.0 m door in the plane x = 2, facing -x."""
    corners = np.array([[2.0, 0.0, 0.0], [2.0, 0.9, 0.0], [2.0, 0.9, 2.0], [2.0, 0.0, 2.0]])
    plane = ScenePlane.from_polygon("front", [-1.0, 0.0, 0.0], corners, 0)
    # door frame: x along the normal, y along the width, z up (yaw pi)
    return DoorCandidate(
        Pose(corners.mean(axis=0), np.array([0.0, 0.0, 1.0, 0.0])),
        0.9,
        2.0,
        corners,
        np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]]),
        0.9,
        plane,  # type: ignore[arg-type]
    )


def test_fuzz_door_feature_recall_inputs(smap: SemanticMap) -> None:
    cand = _candidate()
    tried = [0, 0]
    floats = st.floats(allow_nan=True, allow_infinity=True) | st.floats(-5, 5)

    def features(v: list[float]) -> DoorFeatures | None:
        try:
            return DoorFeatures(*v)
        except InvalidInputError:
            return None

    near = st.builds(
        lambda dy, dz, dx: [2.0 + dx, 0.8 + dy, 1.0 + dz],
        st.floats(-0.3, 0.3),
        st.floats(-1.2, 1.2),
        st.floats(-0.2, 0.2),
    )
    taught = st.builds(
        lambda d: [2.0 + d[0], 0.9 + d[1], 1.0 + d[2], -0.35 + d[3], 0.0 + d[4]],
        st.lists(st.floats(-0.1, 0.1), min_size=5, max_size=5),
    )

    @fuzz(400)
    @given(
        point=st.lists(floats, min_size=0, max_size=4) | near,
        stored=st.lists(st.lists(floats, min_size=5, max_size=5) | taught, max_size=3),
        threshold=st.floats(allow_nan=True) | st.just(0.05),
    )
    def check(point: list[float], stored: list[list[float]], threshold: float) -> None:
        tried[0] += 1
        doors = {
            f"https://example.org/door{i}": f for i, v in enumerate(stored) if (f := features(v))
        }
        try:
            hit = recall([cand], point, doors, threshold=threshold)
        except (InvalidInputError, NotFoundError) as exc:
            assert str(exc)
            return
        tried[1] += 1
        assert hit.door_id in doors and np.isfinite(hit.similarity)

    check()
    # the map side: door features written for an object are checked before they commit
    before = fingerprint(smap)
    for v in ([1.0, -2.0, 1.0, 0.1, 0.1], [float("nan")] * 5, [1e308] * 5):
        try:
            smap.put(DoorFeaturesRecord(object_iri(0), *v))
        except (InvalidInputError, ShapeViolationError):
            assert fingerprint(smap) == before
        else:
            assert smap.validate() == []
            before = fingerprint(smap)
    print(f"fuzz door-feature recall: {tried[0]} inputs, {tried[1]} recalled")


def test_injection_payloads_in_the_map_api_are_refused_or_stored_verbatim(
    smap: SemanticMap,
) -> None:
    before = fingerprint(smap)
    n = 0
    for payload in INJECTIONS:
        for call in (smap.get_object, smap.handle_of, smap.current_model, smap.episodes):
            n += 1
            try:
                found = call(payload)
            except (InvalidInputError, NotFoundError):
                pass
            else:  # bound as a typed value: simply nothing has that IRI
                assert found in (None, []), (call.__name__, payload, found)
        rec = ArticulatedObjectRecord
        try:
            check_iri(payload)
        except InvalidInputError:
            with pytest.raises(InvalidInputError):
                smap.put(rec(payload, "drawer", KITCHEN, Pose(np.zeros(3)), np.ones(3)))
            assert fingerprint(smap) == before
        else:  # a well-formed IRI (e.g. percent-encoded): one object of exactly that IRI
            smap.put(rec(payload, "drawer", KITCHEN, Pose(np.zeros(3)), np.ones(3)))
            assert smap.get_object(payload).iri == payload
            assert len(smap.list_objects()) == 4
            smap.remove(payload)  # (the two writes' provenance stays, as for any write)
            before = fingerprint(smap)
        n += 1
    # strings are values, never query text: a label holding a payload is stored as it is
    obj = smap.get_object(object_iri(1))
    for payload in INJECTIONS:
        if "\x00" in payload:
            continue
        smap.put(
            ArticulatedObjectRecord(
                obj.iri, obj.kind, obj.kitchen, obj.pose, obj.size, label=payload
            )
        )
        n += 1
        assert smap.get_object(obj.iri).label == payload
    assert {o.iri for o in smap.list_objects()} == {object_iri(i) for i in range(3)}
    assert smap.validate() == []
    # the remote store's parameters travel as escaped VALUES terms
    store = ox.Store()
    remote = RemoteBackend("http://127.0.0.1:1/query", "http://127.0.0.1:1/update")
    for payload in INJECTIONS:
        text = remote._bound("SELECT ?v WHERE { }", {"v": Literal(payload)})
        rows = list(store.query(text))
        assert len(rows) == 1 and rows[0]["v"].value == payload
        try:
            check_iri(payload)
        except InvalidInputError:
            with pytest.raises(InvalidInputError):
                remote._bound("SELECT ?v WHERE { }", {"v": URIRef(payload)})
        else:
            text = remote._bound("SELECT ?v WHERE { }", {"v": URIRef(payload)})
            assert [r["v"].value for r in store.query(text)] == [payload]
        n += 2
    print(f"injection payloads through the map API and bound parameters: {n} inputs")
