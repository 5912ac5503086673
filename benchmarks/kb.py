"""Knowledge-base benchmark: a synthetic map on the embedded Oxigraph store vs rdflib.

Builds a synthetic map of N articulated objects (default 10,000; ``--quick``: 500), each
with a pose, size, handle, articulation model with range and 0-2 episodes (and a cleaning
episode on every third handle), in 10 kitchens.
Measures, in the same run:

- load time of the whole map into the embedded on-disk store (raw N-Triples bulk load, and
  the typed records through ``SemanticMap.put`` in SHACL-validated batches of 500 objects)
  and into rdflib's in-memory ``Graph``;
- the median latency of each named query (whole map and kitchen-scoped variants) through
  ``SemanticMap`` on the embedded store, and of the same SPARQL text (same bindings) on
  rdflib's engine;
- before/after for the episode queries (never opened, last attempt failed): the SPARQL
  text on the embedded store (the remote path) vs ``SemanticMap``'s in-memory episode index;
- the median latency of one SHACL-validated write (object + handle) on the embedded store,
  and the time of ``validate()`` over the whole map.

rdflib runs each query in a child process with a time limit; a query that exceeds it is
reported as "> limit". Targets: nearest-object and handle-of-object under 2 ms at 10,000
objects on the embedded store.

Run: ``.venv/bin/python benchmarks/kb.py [--quick] [--objects N] [--limit-s S] [--no-rdflib]
[--no-typed]`` (``--no-typed`` skips the typed load and ``validate()``, the slow part).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rdflib import RDF

from articulation import Pose
from knowledge import (
    NAMED_QUERIES,
    ArticulatedObjectRecord,
    EpisodeRecord,
    FitQuality,
    HandleRecord,
    ModelRecord,
    PrismaticParameters,
    RevoluteParameters,
    SemanticMap,
)
from knowledge._rdf import plan_record
from knowledge.namespaces import ARTIMAP

EX = "https://example.org/bench/"
KINDS = ["drawer", "cabinet_door", "refrigerator", "dishwasher", "oven", "drawer"]
T0 = datetime(2026, 1, 1, tzinfo=UTC)


def synthetic_records(n: int, seed: int = 7) -> list[Any]:
    """Records of a synthetic map with ``n`` objects (seeded)."""
    rng = np.random.default_rng(seed)
    records: list[Any] = []
    for i in range(n):
        obj = f"{EX}object/{i}"
        kitchen = f"{EX}kitchen/{i % 10}"
        kind = KINDS[i % len(KINDS)]
        xyz = rng.uniform([0, 0, 0.2], [100, 100, 2.0])
        yaw = float(rng.uniform(-np.pi, np.pi))
        records.append(
            ArticulatedObjectRecord(
                obj,
                kind,  # type: ignore[arg-type]
                kitchen,
                Pose.from_xyz_rpy(xyz, (0, 0, yaw)),
                rng.uniform(0.3, 0.9, 3),
            )
        )
        records.append(
            HandleRecord(
                obj + "/handle",
                obj,
                ["bar", "knob", "lever"][i % 3],  # type: ignore[arg-type]
                Pose.from_xyz_rpy(np.add(xyz, (0.03, 0, 0.05)), (np.pi / 2, 0, yaw)),
                specular=bool(i % 4 == 0),
                length=0.3,
            )
        )
        if kind == "drawer":
            params: Any = PrismaticParameters(xyz, (np.cos(yaw), np.sin(yaw), 0.0))
            mkind, rng_q = "prismatic", (0.0, 0.45)
        else:
            params = RevoluteParameters(np.add(xyz, (0, 0.3, 0)), (0.0, 0.0, 1.0), 0.4)
            mkind, rng_q = "revolute", (0.0, 1.6)
        records.append(
            ModelRecord(
                obj + "/model/1",
                obj,
                mkind,  # type: ignore[arg-type]
                params,
                rng_q,
                "learned",
                FitQuality(0.95, 0.9, 200),
            )
        )
        for k in range(int(rng.integers(0, 3))):
            start = T0 + timedelta(minutes=int(rng.integers(0, 100000)))
            failed = bool(rng.uniform() < 0.3)
            records.append(
                EpisodeRecord(
                    f"{EX}episode/{i}/{k}",
                    obj,
                    "explore",
                    "r1",
                    start,
                    start + timedelta(seconds=30),
                    "failed" if failed else "succeeded",
                    "grasp_failed" if failed else None,
                    0.2,
                )
            )
        if i % 3 == 0:  # a cleaning round visited every third handle
            start = T0 + timedelta(days=int(rng.integers(0, 60)))
            records.append(
                EpisodeRecord(
                    f"{EX}clean/{i}",
                    obj + "/handle",
                    "clean",
                    "r2",
                    start,
                    start + timedelta(seconds=60),
                    "succeeded",
                    None,
                )
            )
    return records


def to_ntriples(records: list[Any]) -> str:
    lines = []
    for r in records:
        for s, p, o in plan_record(r).triples:
            lines.append(f"{s.n3()} {p.n3()} {o.n3()} .")
    # kitchens
    for k in range(10):
        lines.append(f"<{EX}kitchen/{k}> <{RDF.type}> <{ARTIMAP.Kitchen}> .")
    return "\n".join(lines) + "\n"


def median_ms(fn: Callable[[], object], *, reps: int, budget_s: float) -> float:
    fn()  # warm up
    times = []
    start = time.perf_counter()
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
        if time.perf_counter() - start > budget_s and len(times) >= 3:
            break
    return statistics.median(times) * 1e3


#: The named queries the in-memory episode index answers.
EPISODE_QUERIES = (
    "never_opened",
    "never_opened_in_kitchen",
    "last_attempt_failed",
    "last_attempt_failed_in_kitchen",
)


def cases(n: int) -> list[tuple[str, str, dict[str, Any]]]:
    """(name, named query, bindings as plain values) for the benchmark."""
    obj = f"{EX}object/{n // 2}"
    kitchen = f"{EX}kitchen/3"
    return [
        ("nearest_object", "nearest_object", {"px": 50.0, "py": 50.0, "pz": 1.0, "frame": "map"}),
        ("handle_of", "handle_of", {"object": ("iri", obj)}),
        ("current_model", "current_model", {"object": ("iri", obj)}),
        ("never_opened_in_kitchen", "never_opened_in_kitchen", {"kitchen": ("iri", kitchen)}),
        ("never_opened (whole map)", "never_opened", {}),
        ("last_failed_in_kitchen", "last_attempt_failed_in_kitchen", {"kitchen": ("iri", kitchen)}),
        ("last_failed (whole map)", "last_attempt_failed", {}),
        (
            "objects_by_kind_in_kitchen",
            "objects_by_kind_in_kitchen",
            {"class": ("iri", str(ARTIMAP.Drawer)), "kitchen": ("iri", kitchen)},
        ),
        ("objects_by_kind (whole map)", "objects_by_kind", {"class": ("iri", str(ARTIMAP.Drawer))}),
        (
            "handles_not_cleaned_since",
            "handles_not_cleaned_since",
            {"since": ("dt", (T0 + timedelta(days=30)).isoformat())},
        ),
    ]


def _rdflib_bindings(b: dict[str, Any]) -> dict[str, Any]:
    from rdflib import XSD, Literal, URIRef

    out: dict[str, Any] = {}
    for k, v in b.items():
        if isinstance(v, tuple) and v[0] == "dt":
            out[k] = Literal(v[1], datatype=XSD.dateTime)
        elif isinstance(v, tuple):
            out[k] = URIRef(v[1])
        elif isinstance(v, float):
            out[k] = Literal(repr(v), datatype=XSD.double)
        else:
            out[k] = Literal(v)
    return out


def _rdflib_worker(nt: str, conn: Any) -> None:
    """Child process: parse the map into an rdflib Graph once, then answer queries."""
    from rdflib import Graph

    g = Graph()
    t = time.perf_counter()
    g.parse(data=nt, format="nt")
    conn.send((time.perf_counter() - t) * 1e3)
    while True:
        msg = conn.recv()
        if msg is None:
            return
        name, bindings = msg
        text = NAMED_QUERIES[name][0]
        init = _rdflib_bindings(bindings)
        conn.send(
            median_ms(
                lambda text=text, init=init: list(g.query(text, initBindings=init)),
                reps=20,
                budget_s=5.0,
            )
        )


class RdflibRunner:
    """The rdflib side, in a child process so that a query can be stopped at a time limit."""

    def __init__(self, nt: str, limit_s: float) -> None:
        self.nt = nt
        self.limit_s = limit_s
        self.load_ms: float | None = None
        self._start()

    def _start(self) -> None:
        ctx = mp.get_context("fork")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_rdflib_worker, args=(self.nt, child), daemon=True)
        self.proc.start()
        # loading may take long on big maps; allow ten query limits
        load = self.conn.recv() if self.conn.poll(self.limit_s * 10) else None
        if self.load_ms is None:
            self.load_ms = load

    def measure(self, name: str, bindings: dict[str, Any]) -> float | None:
        self.conn.send((name, bindings))
        if self.conn.poll(self.limit_s):
            result: float = self.conn.recv()
            return result
        self.proc.kill()
        self.proc.join()
        self._start()
        return None

    def close(self) -> None:
        if self.proc.is_alive():
            self.conn.send(None)
            self.proc.join(timeout=5)
            if self.proc.is_alive():
                self.proc.kill()


def embedded_call(smap: SemanticMap, name: str, b: dict[str, Any]) -> Callable[[], object]:
    if name == "nearest_object":
        return lambda: smap.nearest_object((b["px"], b["py"], b["pz"]))
    if name == "handle_of":
        return lambda: smap.handle_of(b["object"][1])
    if name == "current_model":
        return lambda: smap.current_model(b["object"][1])
    if name == "never_opened":
        return smap.objects_never_opened
    if name == "last_attempt_failed":
        return smap.objects_last_failed
    if name == "objects_by_kind":
        return lambda: smap.objects_by_kind("drawer")
    if name == "handles_not_cleaned_since":
        since = datetime.fromisoformat(b["since"][1])
        return lambda: smap.handles_not_cleaned_since(since)
    kitchen = b["kitchen"][1]
    if name == "never_opened_in_kitchen":
        return lambda: smap.objects_never_opened(kitchen=kitchen)
    if name == "last_attempt_failed_in_kitchen":
        return lambda: smap.objects_last_failed(kitchen=kitchen)
    return lambda: smap.objects_by_kind("drawer", kitchen=kitchen)


def typed_load_ms(records: list[Any], path: str, batch: int = 500) -> tuple[float, float, int]:
    """Load ``records`` through ``SemanticMap.put`` (SHACL-validated) in batches of objects;
    then validate the whole map. Returns (load ms, validate ms, violations)."""
    with SemanticMap.open(path) as smap:
        t = time.perf_counter()
        chunk: list[Any] = []
        objects = 0
        for r in records:
            if isinstance(r, ArticulatedObjectRecord):
                if objects == batch:
                    smap.put(*chunk, robot="bench")
                    chunk, objects = [], 0
                objects += 1
            chunk.append(r)
        if chunk:
            smap.put(*chunk, robot="bench")
        load = (time.perf_counter() - t) * 1e3
        t = time.perf_counter()
        violations = smap.validate()
        return load, (time.perf_counter() - t) * 1e3, len(violations)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="500 objects, short rdflib limit")
    ap.add_argument("--objects", type=int, default=None, help="number of objects (default 10000)")
    ap.add_argument("--limit-s", type=float, default=None, help="rdflib time limit per query")
    ap.add_argument("--no-rdflib", action="store_true", help="skip the rdflib side (faster)")
    ap.add_argument(
        "--no-typed", action="store_true", help="skip the typed load and validate() (faster)"
    )
    args = ap.parse_args(argv)
    n = args.objects or (500 if args.quick else 10_000)
    limit_s = args.limit_s or (20.0 if args.quick else 120.0)

    t = time.perf_counter()
    records = synthetic_records(n)
    nt = to_ntriples(records)
    n_triples = nt.count("\n")
    print(
        f"synthetic map: {n} objects, {n_triples} triples (built in {time.perf_counter() - t:.1f} s)"
    )

    rows: list[tuple[str, float | None, float | None]] = []
    with tempfile.TemporaryDirectory() as tmp:
        typed_ms, validate_ms, n_violations = (
            (math.nan, math.nan, 0)
            if args.no_typed
            else typed_load_ms(records, str(Path(tmp) / "typed"))
        )
        smap = SemanticMap.open(str(Path(tmp) / "map"))
        backend = smap._backend
        import pyoxigraph as ox

        t = time.perf_counter()
        backend.load_default(nt.encode("utf-8"), ox.RdfFormat.N_TRIPLES)  # type: ignore[attr-defined]
        load_embedded = (time.perf_counter() - t) * 1e3
        rdflib_runner = None if args.no_rdflib else RdflibRunner(nt, limit_s)
        rdflib_load = None if rdflib_runner is None else rdflib_runner.load_ms
        rows.append(("load (N-Triples, raw)", load_embedded, rdflib_load))
        rows.append(("load (typed put, validated)", typed_ms, None))
        t = time.perf_counter()
        smap.nearest_object((0.0, 0.0, 0.0))
        index_ms = (time.perf_counter() - t) * 1e3

        for label, name, b in cases(n):
            emb = median_ms(embedded_call(smap, name, b), reps=200, budget_s=3.0)
            ref = None if rdflib_runner is None else rdflib_runner.measure(name, b)
            rows.append((label, emb, ref))

        # before/after: the episode queries as SPARQL on the store (how SemanticMap answered
        # them before the episode index, and how it still does on a remote store)
        from rdflib import URIRef

        smap._episode_idx = None  # type: ignore[attr-defined]
        t = time.perf_counter()
        smap.objects_never_opened()
        episode_index_ms = (time.perf_counter() - t) * 1e3
        after = dict((label, e) for label, e, _ in rows)
        episode_rows: list[tuple[str, float, float, float]] = []
        for label, name, b in cases(n):
            if name not in EPISODE_QUERIES:
                continue
            text = NAMED_QUERIES[name][0]
            binds = {"kitchen": URIRef(b["kitchen"][1])} if "kitchen" in b else None
            before = median_ms(
                lambda t=text, bb=binds: backend.select(t, bb), reps=30, budget_s=5.0
            )
            call = embedded_call(smap, name, b)

            def uncached(c: Callable[[], object] = call) -> object:
                smap._episode_idx._cache.clear()  # type: ignore[attr-defined]
                return c()

            cold = median_ms(uncached, reps=100, budget_s=3.0)
            episode_rows.append((label, before, after[label], cold))

        # the nearest query as SPARQL on Oxigraph (what a remote store runs), for reference
        from rdflib import XSD, Literal

        sparql_nearest = median_ms(
            lambda: backend.select(
                NAMED_QUERIES["nearest_object"][0],
                {
                    "px": Literal("50.0", datatype=XSD.double),
                    "py": Literal("50.0", datatype=XSD.double),
                    "pz": Literal("1.0", datatype=XSD.double),
                    "frame": Literal("map"),
                },
            ),
            reps=50,
            budget_s=3.0,
        )
        counter = iter(range(10**9))

        def write() -> None:
            i = next(counter)
            obj = f"{EX}new/{i}"
            smap.put(
                ArticulatedObjectRecord(
                    obj, "drawer", f"{EX}kitchen/1", Pose((1.0, 2.0, 0.5)), (0.5, 0.2, 0.5)
                ),
                HandleRecord(obj + "/handle", obj, "bar", Pose((1.03, 2.0, 0.55)), specular=False),
                robot="bench",
            )

        write_ms = median_ms(write, reps=30, budget_s=10.0)
        smap.close()
        if rdflib_runner is not None:
            rdflib_runner.close()

    print()
    print(f"{'operation':30s} {'embedded ms':>12s} {'rdflib ms':>12s} {'rdflib/embedded':>16s}")
    print("-" * 73)
    for label, emb, ref in rows:
        if args.no_rdflib or label.startswith("load (typed"):
            ref_s, ratio = f"{'-':>12s}", f"{'-':>16s}"
        elif ref is not None:
            ref_s = f"{ref:12.3f}"
            ratio = f"{ref / emb:16.1f}" if emb else f"{'-':>16s}"
        else:
            ref_s = f"{'> ' + str(int(limit_s * 1000)):>12s}"
            ratio = f"{'> ' + format(limit_s * 1000 / emb, '.0f'):>16s}" if emb else f"{'-':>16s}"
        print(f"{label:30s} {emb:12.3f} {ref_s} {ratio}")
    print("-" * 73)
    print()
    print("episode queries: SPARQL on the embedded store (before) vs the episode index (after)")
    print("(index: answer cached until the next write; after a write: recomputed from the index)")
    print(
        f"{'query':30s} {'SPARQL ms':>10s} {'index ms':>10s} {'ratio':>8s} "
        f"{'after write':>12s} {'ratio':>8s}"
    )
    print("-" * 82)
    for label, before, idx, cold in episode_rows:
        print(
            f"{label:30s} {before:10.3f} {idx:10.3f} {before / idx:8.0f} "
            f"{cold:12.3f} {before / cold:8.0f}"
        )
    print("-" * 82)
    print(f"episode index build on first episode query: {episode_index_ms:.1f} ms")
    print(f"nearest_object as SPARQL on Oxigraph (remote path): {sparql_nearest:.3f} ms")
    print(f"spatial index build on first nearest query: {index_ms:.1f} ms")
    print(f"one SHACL-validated write (object + handle), embedded: {write_ms:.1f} ms")
    print(f"validate() of the whole typed map: {validate_ms:.0f} ms ({n_violations} violations)")
    emb = dict((label, e) for label, e, _ in rows)
    ok = emb["nearest_object"] < 2.0 and emb["handle_of"] < 2.0
    print(
        f"target (n={n}): nearest_object {emb['nearest_object']:.3f} ms, handle_of "
        f"{emb['handle_of']:.3f} ms, both < 2 ms: {'PASS' if ok else 'FAIL'}"
        + ("" if n >= 10_000 else " (target is defined at 10,000 objects)")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
