"""Service benchmark: SPARQL round trip and throughput over zenoh and HTTP.

Run: ``.venv/bin/python benchmarks/service.py`` (``--quick`` for a smoke run).

A service process (this script with ``--serve``) holds an in-memory map of N drawers with
handles and serves it over zenoh (tcp on loopback, multicast scouting off) and HTTP; it
also declares a raw zenoh echo queryable, the floor any zenoh request pays. This process is
the client. Measured, for a small query (one object's handle pose: a named query a planner
runs) and a large one (every object with its label and position):

- round trip: median and p90 of sequential requests, milliseconds;
- throughput: requests per second with 4 concurrent client threads.

The ratio column is the median against the raw zenoh echo measured in the same run.
Target: the small query under 1 ms median over zenoh on loopback.
"""

from __future__ import annotations

import argparse
import http.client
import json
import select
import socket
import statistics
import subprocess
import sys
import threading
import time
import urllib.parse
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# the repository first, always: benchmarks/articulation.py must not shadow the package
sys.path[:] = [str(REPO), *(p for p in sys.path if p != str(REPO))]

AM = "https://w3id.org/artimap#"
OBJ = "https://w3id.org/artimap/data/object/bench{}"
SMALL = (
    "SELECT ?handle ?x ?y ?z WHERE {{ <{obj}> <" + AM + "hasHandle> ?handle . "
    "?handle <" + AM + "hasPose> ?p . ?p <" + AM + "x> ?x ; <" + AM + "y> ?y ; <" + AM + "z> ?z }}"
)
LARGE = (
    "SELECT ?o ?label ?x ?y ?z WHERE { ?o a <" + AM + "Drawer> ; <" + AM + "label> ?label ; "
    "<" + AM + "hasPose> ?p . ?p <" + AM + "x> ?x ; <" + AM + "y> ?y ; <" + AM + "z> ?z }"
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# server side ------------------------------------------------------------------------------
def serve(endpoint: str, n: int) -> int:
    import numpy as np
    import zenoh

    from articulation import Pose
    from knowledge import ArticulatedObjectRecord, HandleRecord, SemanticMap
    from robot_iface.service import Limits, ServeOptions, Service, ServiceConfig

    smap = SemanticMap.open("memory:")
    q0 = np.array([0.0, 0.0, 0.0, 1.0])
    batch = []
    for i in range(n):
        p = np.array([0.3 * (i % 50), 0.5 * (i // 50), 0.8])
        batch.append(
            ArticulatedObjectRecord(
                OBJ.format(i),
                "drawer",
                "https://w3id.org/artimap/data/kitchen/bench",
                Pose(p, q0),
                np.array([0.5, 0.2, 0.5]),
                label=f"drawer {i}",
            )
        )
        batch.append(
            HandleRecord(
                OBJ.format(i) + "/handle",
                OBJ.format(i),
                "bar",
                Pose(p + np.array([0.03, 0, 0.05]), q0),
            )
        )
        if len(batch) >= 400:
            smap.add(*batch)
            batch = []
    if batch:
        smap.add(*batch)
    config = ServiceConfig(limits=Limits(max_results=max(10_000, 2 * n), max_concurrent_queries=4))
    options = ServeOptions(
        map="memory:", zenoh_listen=(endpoint,), http="127.0.0.1:0", config=config
    )
    with Service(options, smap=smap) as service:
        assert service.zenoh is not None

        def echo(q: zenoh.Query) -> None:
            q.reply(q.key_expr, q.payload.to_bytes() if q.payload is not None else b"")

        qa = service.zenoh.session.declare_queryable("bench/echo", echo)
        print(json.dumps({"ready": True, **service.endpoints}), flush=True)
        sys.stdin.read()
        qa.undeclare()
    return 0


# client side ------------------------------------------------------------------------------
def timed(fn: Callable[[], object], reps: int) -> list[float]:
    for _ in range(min(20, reps)):
        fn()  # warm up (connections, caches)
    out = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def throughput(make: Callable[[], Callable[[], object]], seconds: float, threads: int = 4) -> float:
    count = [0] * threads
    stop = time.perf_counter() + seconds

    def run(k: int) -> None:
        fn = make()
        while time.perf_counter() < stop:
            fn()
            count[k] += 1

    ts = [threading.Thread(target=run, args=(k,)) for k in range(threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    return sum(count) / seconds


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="small map, few repetitions")
    ap.add_argument("--serve", metavar="ENDPOINT", help=argparse.SUPPRESS)
    ap.add_argument("--objects", type=int, default=None)
    args = ap.parse_args()
    n = args.objects or (200 if args.quick else 2000)
    if args.serve:
        return serve(args.serve, n)
    reps = 50 if args.quick else 500
    seconds = 0.5 if args.quick else 3.0
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, __file__, "--serve", endpoint, "--objects", str(n)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], 300)
        info = json.loads(proc.stdout.readline()) if ready else None
        if not info:
            print("the service did not start", file=sys.stderr)
            return 1
        from robot_iface.service import ZenohClient

        host, port = urllib.parse.urlsplit(info["http"]).netloc.split(":")
        small = SMALL.format(obj=OBJ.format(n // 2))
        with ZenohClient([endpoint], timeout_s=60) as zc:

            def z_echo() -> object:
                return zc.request("bench/echo", b"x" * 64)

            def z_query(text: str) -> Callable[[], object]:
                return lambda: zc.sparql(text)

            def http_query(text: str) -> Callable[[], Callable[[], object]]:
                def make() -> Callable[[], object]:
                    conn = http.client.HTTPConnection(host, int(port), timeout=60)
                    path = "/sparql?query=" + urllib.parse.quote(text)

                    def go() -> object:
                        conn.request(
                            "GET", path, headers={"Accept": "application/sparql-results+json"}
                        )
                        resp = conn.getresponse()
                        body = resp.read()
                        if resp.status != 200:
                            raise RuntimeError(body[:200])
                        return body

                    return go

                return make

            rows_large = len(json.loads(zc.sparql(LARGE)[1])["results"]["bindings"])
            rows_small = len(json.loads(zc.sparql(small)[1])["results"]["bindings"])
            cases: list[tuple[str, Callable[[], object], Callable[[], Callable[[], object]]]] = [
                ("zenoh raw echo (floor)", z_echo, lambda: z_echo),
                (f"zenoh small query ({rows_small} row)", z_query(small), lambda: z_query(small)),
                (f"http  small query ({rows_small} row)", http_query(small)(), http_query(small)),
                (f"zenoh large query ({rows_large} rows)", z_query(LARGE), lambda: z_query(LARGE)),
                (f"http  large query ({rows_large} rows)", http_query(LARGE)(), http_query(LARGE)),
            ]
            results = []
            for name, fn, make in cases:
                large = "large" in name
                lat = timed(fn, max(10, reps // 10) if large else reps)
                tput = throughput(make, seconds)
                results.append(
                    (name, statistics.median(lat), sorted(lat)[int(0.9 * (len(lat) - 1))], tput)
                )
        floor = results[0][1]
        print(
            f"\nartimap service benchmark: {n} objects in the map, loopback, {'quick' if args.quick else 'full'} run"
        )
        print(f"{'case':<34} {'median ms':>10} {'p90 ms':>9} {'req/s (4 thr)':>14} {'x echo':>8}")
        for name, med, p90, tput in results:
            print(f"{name:<34} {med:>10.3f} {p90:>9.3f} {tput:>14.0f} {med / floor:>8.1f}")
        small_z = results[1][1]
        verdict = "met" if small_z < 1.0 else "MISSED"
        print(f"\ntarget: small query over zenoh < 1 ms median: {small_z:.3f} ms ({verdict})")
    finally:
        if proc.stdin is not None:
            proc.stdin.close()
        proc.wait(timeout=30)
    return 0


if __name__ == "__main__":
    sys.exit(main())
