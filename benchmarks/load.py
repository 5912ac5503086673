"""Load benchmark: many SPARQL clients over zenoh and HTTP, a fleet publishing state, a
robot running tasks, all at once, on loopback. Bounded and self-stopping.

Run: ``.venv/bin/python benchmarks/load.py`` (``--quick`` for a small run; ``--json FILE``
writes the figures).

Processes:

- the service (this script with ``--serve``): an in-memory map of ``--objects`` drawers,
  served over zenoh and HTTP with limits (``query_timeout_s`` 5 s, ``max_results`` 2000,
  ``--max-concurrent`` evaluations at once, default 4); it serves ``--robots`` robots that publish their state at
  10 Hz, and one of them (``r0``) runs tasks: a task is 1 s of "motion" and an episode
  written to the map. A control loop thread in the same process runs at 100 Hz and records
  its largest gap between two iterations: the service's query work must never starve it.
- ``--clients`` client processes (this script with ``--client``), half over zenoh, half
  over HTTP, each sending ``--queries`` queries: 90 % a small named query (one object's
  handle pose), 9 % a list query (every drawer's label), 1 % a heavy cross product that
  the result limit must cut off (answered with ``too_many_results``: counted as
  "limited", not as an error);
- a bystander: the same 100 Hz loop alone in a process of its own, the machine's own
  scheduling noise under the same load (on a shared 2-core machine it is large: a loop in
  the service process that stops no longer than the bystander is not starved by the
  service);
- this process: subscribes to every robot's state (rate per robot), submits tasks to
  ``r0`` one after the other while the clients run, and measures the small query alone
  before the load starts (the baseline of the ratio column).

With ``--split`` the run takes the building layout of docs/deployment.md instead: the map
in an ``oxigraph serve``, a map service (the planners' queries) and a robot process (the
robots, their tasks and the control loop) as separate processes, all through a zenoh
router; the robots' keys use the prefix ``fleet`` so that the planners' queries reach the
map service only.

Reported: per transport the number of queries, errors (anything but a result or the
expected limit), limited, p50/p99/max latency in ms and p50 against the unloaded baseline;
the control loop's largest gap and its share of time in gaps over 100 ms, with no load and
under load, next to the bystander's; the lowest state rate of any robot; tasks run.
Everything stops after ``--budget-s`` seconds at most (clients are killed, the run
reports what it got and fails).
"""

from __future__ import annotations

import argparse
import json
import random
import select
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
# the repository first, always: benchmarks/articulation.py must not shadow the package
sys.path[:] = [str(REPO), *(p for p in sys.path if p != str(REPO))]

AM = "https://w3id.org/artimap#"
OBJ = "https://w3id.org/artimap/data/load/object{}"
KITCHEN = "https://w3id.org/artimap/data/load/kitchen"
SMALL = (
    "SELECT ?handle ?x ?y ?z WHERE {{ <{obj}> <" + AM + "hasHandle> ?handle . "
    "?handle <" + AM + "hasPose> ?p . ?p <" + AM + "x> ?x ; <" + AM + "y> ?y ; <" + AM + "z> ?z }}"
)
LIST = "SELECT ?o ?label WHERE { ?o a <" + AM + "Drawer> ; <" + AM + "label> ?label }"
HEAVY = "SELECT * WHERE { ?a ?b ?c . ?d ?e ?f }"
TOKEN = "load-benchmark-token-0123456789"
CONFIG = """
[limits]
query_timeout_s = 5.0
max_results = 2000
max_concurrent_queries = {concurrent}

[[credentials]]
name = "load"
token = "{token}"
scopes = ["update", "task"]
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# the service -------------------------------------------------------------------------------
def serve(args: argparse.Namespace) -> int:
    from datetime import UTC, datetime

    import numpy as np

    from articulation import Pose
    from knowledge import ArticulatedObjectRecord, EpisodeRecord, HandleRecord, SemanticMap
    from robot_iface.service import (
        ServeOptions,
        Service,
        TaskContext,
        TaskOutcome,
        TaskRequest,
        load_config,
        resolve_object,
    )

    smap = SemanticMap.open(args.map)
    records: list[Any] = []
    q = np.array([0.0, 0.0, 0.0, 1.0])
    for i in range(args.objects):
        obj = OBJ.format(i)
        pos = np.array([0.5 * (i % 20), 0.6 * (i // 20), 0.8])
        records.append(
            ArticulatedObjectRecord(
                obj, "drawer", KITCHEN, Pose(pos, q), np.array([0.5, 0.2, 0.5]), label=f"d{i}"
            )
        )
        records.append(HandleRecord(obj + "/handle", obj, "bar", Pose(pos + 0.03, q)))
    if not smap.list_objects():
        smap.add(*records)

    class Executor:
        runs = 0

        def resolve(self, request: TaskRequest) -> str:
            return resolve_object(smap, request)

        def __call__(self, request: TaskRequest, obj: str, context: TaskContext) -> TaskOutcome:
            start = datetime.now(UTC)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 1.0 and not context.cancelled():
                context.progress(time.monotonic() - t0)
                time.sleep(0.02)
            iri = f"https://w3id.org/artimap/data/load/episode/{time.time_ns()}"
            smap.put(
                EpisodeRecord(
                    iri, obj, request.action, "r0", start, datetime.now(UTC), "succeeded"
                ),
                robot="r0",
            )
            Executor.runs += 1
            return TaskOutcome(True, object=obj, episode=iri)

    options = ServeOptions(
        map="memory:",
        zenoh_listen=(args.endpoint,) if args.endpoint else (),
        zenoh_connect=(args.connect,) if args.connect else (),
        http=f"127.0.0.1:{args.http_port}" if args.http_port else None,
        config=load_config(Path(args.config)),
        query_process=args.query_process,
    )
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    gap: dict[str, Any] = {"n": 0, "late": [], "late_plain": []}

    def control_loop(priority: bool) -> None:
        """100 Hz; with ``priority`` it sleeps through ``CONTROL_PRIORITY`` (the query
        threads step aside when it is due), else with a plain ``time.sleep``."""
        from robot_iface.service import CONTROL_PRIORITY

        late = gap["late"] if priority else gap["late_plain"]
        last = time.monotonic()
        while not stop.is_set():
            if priority:
                CONTROL_PRIORITY.sleep_until(last + 0.01)
            else:
                time.sleep(0.01)
            now = time.monotonic()
            if now - last > 0.02:  # (wall time, gap) of every late iteration
                late.append((time.time(), now - last))
            if priority:
                gap["n"] += 1
            last = now

    with Service(options, smap=smap) as service:
        for r in range(args.robots):
            rid = f"r{r}"

            def state(r: int = r) -> dict[str, Any]:
                return {"time_robot": time.time(), "base": {"x": 0.1 * r, "y": 0.0, "yaw": 0.0}}

            service.add_robot(rid, executor=Executor() if r == 0 else None, state=state)
        loop = threading.Thread(target=control_loop, args=(True,), daemon=True)
        loop.start()
        plain = threading.Thread(target=control_loop, args=(False,), daemon=True)
        plain.start()
        http = None if service.http is None else service.http.url
        print(json.dumps({"ready": True, "http": http}), flush=True)
        stop.wait()
        loop.join(timeout=5)
        plain.join(timeout=5)
        from robot_iface.service import CONTROL_PRIORITY

        print(
            json.dumps(
                {
                    "late": gap["late"],
                    "late_plain": gap["late_plain"],
                    "loop_iterations": gap["n"],
                    "tasks_run": Executor.runs,
                    "pauses": CONTROL_PRIORITY.pauses,
                    "paused_s": CONTROL_PRIORITY.paused_s,
                }
            ),
            flush=True,
        )
    smap.close()
    return 0


def router(endpoint: str) -> int:
    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("listen/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = zenoh.open(cfg)
    print(json.dumps({"ready": True}), flush=True)
    stop.wait()
    session.close()  # type: ignore[no-untyped-call]
    print(json.dumps({}), flush=True)
    return 0


def _start(argv: list[str]) -> tuple[subprocess.Popen[str], dict[str, Any]]:
    proc = subprocess.Popen(
        argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], 120)
    line = proc.stdout.readline() if ready else ""
    if not line:
        proc.kill()
        raise RuntimeError(f"{argv[2:4]} did not start: {proc.communicate()[1][-3000:]}")
    return proc, json.loads(line)


def _oxigraph(port: int, location: str) -> subprocess.Popen[bytes]:
    proc = subprocess.Popen(
        [str(Path(sys.executable).parent / "oxigraph"), "serve", "--location", location,
         "--bind", f"127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.monotonic() + 30
    while True:
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/query?query=ASK%7B%7D", timeout=1)
            return proc
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("oxigraph serve did not start") from None
            time.sleep(0.1)


# a client ----------------------------------------------------------------------------------
def client(args: argparse.Namespace) -> int:
    rng = random.Random(args.seed)
    n_out = [0]

    class _Out:
        """Each result is printed at once, as a JSON line [kind, seconds, outcome], so a run
        stopped at its time budget still reports what was done."""

        def append(self, row: tuple[str, float, str]) -> None:
            n_out[0] += 1
            print(json.dumps(row), flush=n_out[0] % 20 == 0)

    out = _Out()

    def pick() -> tuple[str, str]:
        u = rng.random()
        if u < 0.01:
            return "heavy", HEAVY
        if u < 0.10:
            return "list", LIST
        return "small", SMALL.format(obj=OBJ.format(rng.randrange(args.objects)))

    if args.transport == "zenoh":
        from robot_iface.service import ServiceError, ZenohClient

        with ZenohClient([args.endpoint], timeout_s=30) as c:
            for _ in range(args.queries):
                kind, query = pick()
                t0 = time.perf_counter()
                try:
                    c.select(query)
                    outcome = "ok"
                except ServiceError as exc:
                    outcome = exc.code
                except Exception as exc:  # a lost reply, a broken session: an error
                    outcome = f"client:{type(exc).__name__}"
                out.append((kind, time.perf_counter() - t0, outcome))
    else:
        import http.client

        host, port = urllib.parse.urlsplit(args.endpoint).netloc.split(":")
        conn = http.client.HTTPConnection(host, int(port), timeout=30)
        for _ in range(args.queries):
            kind, query = pick()
            body = urllib.parse.urlencode({"query": query})
            t0 = time.perf_counter()
            try:
                conn.request(
                    "POST",
                    "/sparql",
                    body=body,
                    headers={
                        "Content-Type": "application/x-www-form-urlencoded",
                        "Accept": "application/sparql-results+json",
                    },
                )
                resp = conn.getresponse()
                data = resp.read()
                if resp.status == 200:
                    json.loads(data)
                    outcome = "ok"
                else:
                    outcome = str(json.loads(data).get("error", resp.status))
            except Exception as exc:
                outcome = f"client:{type(exc).__name__}"
                conn.close()
                conn = http.client.HTTPConnection(host, int(port), timeout=30)
            out.append((kind, time.perf_counter() - t0, outcome))
        conn.close()
    print('"done"', flush=True)
    return 0


def bystander() -> int:
    """A 100 Hz loop alone in its own process: the scheduling noise of the machine under
    the same load (no service, no GIL shared with one)."""
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    late: list[tuple[float, float]] = []
    n = 0
    print(json.dumps({"ready": True}), flush=True)
    last = time.monotonic()
    while not stop.is_set():
        time.sleep(0.01)
        now = time.monotonic()
        if now - last > 0.02:
            late.append((time.time(), now - last))
        n += 1
        last = now
    print(json.dumps({"late": late, "loop_iterations": n}), flush=True)
    return 0


# the run -----------------------------------------------------------------------------------
def _pct(values: list[float], p: float) -> float:
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, round(p / 100 * (len(s) - 1)))]


def run(
    *,
    clients: int,
    queries: int,
    robots: int,
    objects: int,
    budget_s: float,
    idle_s: float = 5.0,
    concurrent: int = 4,
    split: bool = False,
    query_process: bool = False,
) -> dict[str, Any]:
    """One bounded load run; the figures (see the module docstring)."""
    import zenoh

    from robot_iface.service import ZenohClient

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    http_port = free_port()
    deadline = time.monotonic() + budget_s
    tmp = tempfile.mkdtemp(prefix="artimap-load-")
    cfg = Path(tmp) / "serve.toml"
    cfg.write_text(CONFIG.format(concurrent=concurrent, token=TOKEN), encoding="utf-8")
    me = str(Path(__file__).resolve())
    base = [sys.executable, me, "--serve", "--config", str(cfg), "--objects", str(objects)]
    if query_process and not split:
        base.append("--query-process")
    procs: list[subprocess.Popen[str]] = []
    helpers: list[subprocess.Popen[Any]] = []  # router, oxigraph, map service (split)
    result: dict[str, Any] = {"complete": False}
    server: subprocess.Popen[str] | None = None
    # split: the robot process serves its robots under their own prefix, so that the
    # planners' queries (artimap/kb/sparql) reach the map service only
    prefix = "fleet" if split else "artimap"
    cfg_robot = Path(tmp) / "robot.toml"
    cfg_robot.write_text(
        CONFIG.format(concurrent=1, token=TOKEN) + '\n[zenoh]\nprefix = "fleet"\n', encoding="utf-8"
    )
    try:
        if split:
            port = free_port()
            helpers.append(_oxigraph(port, str(Path(tmp) / "oxigraph")))
            store = f"sparql+http://127.0.0.1:{port}/query?timeout=5"
            helpers.append(_start([sys.executable, me, "--router", "--endpoint", endpoint])[0])
            mapper, info = _start(
                [*base, "--map", store, "--connect", endpoint, "--http-port", str(http_port),
                 "--robots", "0"]
            )  # fmt: skip
            helpers.append(mapper)
            http_url = info["http"]
            server, _ = _start(
                [*base[:3], "--config", str(cfg_robot), *base[5:], "--map", store,
                 "--connect", endpoint, "--robots", str(robots)]
            )  # fmt: skip
        else:
            server, info = _start(
                [*base, "--endpoint", endpoint, "--http-port", str(http_port), "--robots", str(robots)]
            )  # fmt: skip
            http_url = info["http"]
        watcher, _ = _start([sys.executable, me, "--bystander"])
        helpers.append(watcher)
        counts: dict[str, int] = {}
        lock = threading.Lock()
        with (
            ZenohClient([endpoint], token=TOKEN, timeout_s=30) as zc,
            ZenohClient([endpoint], token=TOKEN, timeout_s=30, prefix=prefix) as robots_client,
        ):

            def on_state(sample: zenoh.Sample) -> None:
                key = str(sample.key_expr)
                with lock:
                    counts[key] = counts.get(key, 0) + 1

            # the machine's own scheduling noise: the control loop with no load at all
            t_idle = (time.time(), time.time() + idle_s)
            time.sleep(idle_s)
            # baseline: the small query alone, before any load
            unloaded = []
            for i in range(200):
                t0 = time.perf_counter()
                zc.select(SMALL.format(obj=OBJ.format(i % objects)))
                unloaded.append(time.perf_counter() - t0)
            sub = zc.session.declare_subscriber(f"{prefix}/robot/*/state", on_state)
            t_start = time.monotonic()
            t_load0 = time.time()
            for k in range(clients):
                transport = "zenoh" if k % 2 == 0 else "http"
                procs.append(
                    subprocess.Popen(
                        [
                            sys.executable,
                            me,
                            "--client",
                            "--transport",
                            transport,
                            "--endpoint",
                            endpoint if transport == "zenoh" else http_url,
                            "--queries",
                            str(queries),
                            "--objects",
                            str(objects),
                            "--seed",
                            str(k),
                        ],
                        cwd=REPO,
                        stdout=subprocess.PIPE,
                        stderr=subprocess.PIPE,
                        text=True,
                    )
                )
            # one robot runs tasks while the clients query
            tasks = {"ok": 0, "failed": 0}

            def task_loop() -> None:
                i = 0
                while any(p.poll() is None for p in procs) and time.monotonic() < deadline:
                    try:
                        acc = robots_client.task(
                            "r0", {"action": "open", "object": OBJ.format(i % objects)}
                        )
                        final = robots_client.wait("r0", acc["task"], timeout_s=60)
                        tasks["ok" if final["status"] == "succeeded" else "failed"] += 1
                    except Exception:
                        tasks["failed"] += 1
                    i += 1

            tl = threading.Thread(target=task_loop, daemon=True)
            tl.start()
            outputs = []
            finished = []
            for p in procs:
                left = max(0.1, deadline - time.monotonic())
                try:
                    stdout, stderr = p.communicate(timeout=left)
                except subprocess.TimeoutExpired:
                    p.kill()
                    stdout, stderr = p.communicate()
                lines = [json.loads(ln) for ln in stdout.splitlines() if ln.strip()]
                finished.append(lines[-1:] == ["done"])
                if p.returncode != 0 and not finished[-1]:
                    print(f"a client stopped early: {stderr[-2000:]}", file=sys.stderr)
                outputs.append([tuple(x) for x in lines if isinstance(x, list)])
            elapsed = time.monotonic() - t_start
            t_load1 = time.time()
            tl.join(timeout=max(1.0, deadline - time.monotonic()))
            sub.undeclare()
        server.send_signal(signal.SIGTERM)
        stdout, _ = server.communicate(timeout=60)
        stats = json.loads([ln for ln in stdout.splitlines() if ln.startswith("{")][-1])
        watcher.send_signal(signal.SIGTERM)
        stdout, _ = watcher.communicate(timeout=30)
        noise = json.loads([ln for ln in stdout.splitlines() if ln.startswith("{")][-1])
        # on a remote store the service reports the store's own timeout as store_error
        limits = {"too_many_results", "timeout"} | ({"store_error"} if split else set())
        rows: dict[str, dict[str, Any]] = {}
        for k, out in enumerate(outputs):
            transport = "zenoh" if k % 2 == 0 else "http"
            row = rows.setdefault(
                transport, {"queries": 0, "errors": 0, "limited": 0, "lat": [], "codes": {}}
            )
            row["not_run"] = row.get("not_run", 0) + queries - len(out)
            for kind, seconds, outcome in out:
                row["queries"] += 1
                if outcome == "ok" and kind != "heavy":
                    row["lat"].append(seconds)
                elif kind == "heavy" and outcome in limits:
                    row["limited"] += 1
                else:
                    row["errors"] += 1
                    row["codes"][f"{kind}:{outcome}"] = row["codes"].get(f"{kind}:{outcome}", 0) + 1
        base_p50 = statistics.median(unloaded)
        table = []
        for transport, row in rows.items():
            lat = row.pop("lat")
            table.append(
                {
                    "transport": transport,
                    **row,
                    "p50_ms": _pct(lat, 50) * 1000,
                    "p99_ms": _pct(lat, 99) * 1000,
                    "max_ms": max(lat, default=float("nan")) * 1000,
                    "x_unloaded": _pct(lat, 50) / base_p50,
                }
            )

        def gap_max(t0: float, t1: float, late: list[Any] = stats["late"]) -> float:
            return max((g for t, g in late if t0 <= t <= t1), default=0.02) * 1000

        def late_share(
            t0: float, t1: float, over_s: float, late: list[Any] = stats["late"]
        ) -> float:
            """Share of the loop's time spent in gaps longer than ``over_s``."""
            return sum(g for t, g in late if t0 <= t <= t1 and g > over_s) / (t1 - t0)

        rates = {
            f"r{r}": counts.get(f"{prefix}/robot/r{r}/state", 0) / elapsed for r in range(robots)
        }
        result = {
            "complete": all(finished),
            "clients": clients,
            "queries_per_client": queries,
            "robots": robots,
            "objects": objects,
            "max_concurrent_queries": concurrent,
            "layout": "split"
            if split
            else ("one process, queries in a child" if query_process else "one process"),
            "elapsed_s": elapsed,
            "baseline_small_p50_ms": base_p50 * 1000,
            "rows": table,
            "errors": sum(r["errors"] for r in table),
            "not_run": sum(r.get("not_run", 0) for r in table),
            "loop_gap_max_ms": gap_max(t_load0, t_load1),
            "loop_gap_idle_max_ms": gap_max(*t_idle),
            "loop_time_in_gaps_over_100ms": late_share(t_load0, t_load1, 0.1),
            "loop_time_in_gaps_over_100ms_idle": late_share(*t_idle, 0.1),
            "plain_loop_gap_max_ms": gap_max(t_load0, t_load1, stats["late_plain"]),
            "plain_loop_time_in_gaps_over_100ms": late_share(
                t_load0, t_load1, 0.1, stats["late_plain"]
            ),
            "query_pauses": stats["pauses"],
            "query_paused_s": stats["paused_s"],
            "bystander_gap_max_ms": gap_max(t_load0, t_load1, noise["late"]),
            "bystander_time_in_gaps_over_100ms": late_share(t_load0, t_load1, 0.1, noise["late"]),
            "loop_iterations": stats["loop_iterations"],
            "state_rate_min_hz": min(rates.values()),
            "state_rate_max_hz": max(rates.values()),
            "tasks_ok": tasks["ok"],
            "tasks_failed": tasks["failed"],
        }
        return result
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        if server is not None and server.poll() is None:
            server.kill()
            server.wait()
        for h in reversed(helpers):
            if h.poll() is None:
                h.terminate()
                try:
                    h.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    h.kill()
                    h.wait()
        shutil.rmtree(tmp, ignore_errors=True)


def starved(res: dict[str, Any]) -> bool:
    """The control loop counts as starved if it stopped for longer than 2 s, 5 times its
    longest stop with no load and 3 times the longest stop of a loop alone in its own
    process under the same load (the machine's own noise), or a robot's state rate fell
    below 2 Hz."""
    bound = max(2000.0, 5 * res["loop_gap_idle_max_ms"], 3 * res["bystander_gap_max_ms"])
    gap = res["loop_gap_max_ms"] > bound
    return bool(gap or res["state_rate_min_hz"] < 2.0)


def print_table(res: dict[str, Any]) -> None:
    print(
        f"load: {res['clients']} clients x {res['queries_per_client']} queries, "
        f"{res['robots']} robots at 10 Hz, {res['objects']} objects, "
        f"max_concurrent_queries {res['max_concurrent_queries']}, layout: {res['layout']}, "
        f"{res['elapsed_s']:.1f} s"
    )
    print("| transport | queries | errors | limited | p50 ms | p99 ms | max ms | p50 x unloaded |")
    print("|---|---|---|---|---|---|---|---|")
    for r in res["rows"]:
        print(
            f"| {r['transport']} | {r['queries']} | {r['errors']} | {r['limited']} | "
            f"{r['p50_ms']:.2f} | {r['p99_ms']:.2f} | {r['max_ms']:.1f} | {r['x_unloaded']:.1f} |"
        )
    print(f"unloaded small query over zenoh (baseline): p50 {res['baseline_small_p50_ms']:.2f} ms")
    print(
        f"control loop (100 Hz, in the {'robot' if res['layout'] == 'split' else 'service'} "
        f"process): largest gap under load "
        f"{res['loop_gap_max_ms']:.1f} ms; with no load at all {res['loop_gap_idle_max_ms']:.1f} ms "
        f"(the machine's own scheduling noise); {res['loop_iterations']} iterations; time "
        f"in gaps > 100 ms: {100 * res['loop_time_in_gaps_over_100ms']:.1f} % under load, "
        f"{100 * res['loop_time_in_gaps_over_100ms_idle']:.1f} % idle"
    )
    print(
        f"the same loop without priority (plain time.sleep, same process, same time): largest "
        f"gap {res['plain_loop_gap_max_ms']:.1f} ms, time in gaps > 100 ms "
        f"{100 * res['plain_loop_time_in_gaps_over_100ms']:.1f} %; query threads paused for "
        f"the loop {res['query_pauses']} times, {res['query_paused_s']:.2f} s in all"
    )
    print(
        f"a 100 Hz loop alone in its own process during the load (the machine's noise): "
        f"largest gap {res['bystander_gap_max_ms']:.1f} ms, time in gaps > 100 ms "
        f"{100 * res['bystander_time_in_gaps_over_100ms']:.1f} %"
    )
    if res["not_run"]:
        print(f"NOT COMPLETE: {res['not_run']} queries not sent within the time budget")
    print(
        f"robot state: lowest rate {res['state_rate_min_hz']:.1f} Hz, highest "
        f"{res['state_rate_max_hz']:.1f} Hz (nominal 10)"
    )
    print(f"tasks on r0: {res['tasks_ok']} succeeded, {res['tasks_failed']} failed")
    for r in res["rows"]:
        if r["codes"]:
            print(f"errors ({r['transport']}): {r['codes']}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="4 clients x 100 queries, 20 robots")
    p.add_argument("--json", type=Path, help="also write the figures as JSON here")
    p.add_argument("--clients", type=int)
    p.add_argument("--queries", type=int)
    p.add_argument("--robots", type=int, default=20)
    p.add_argument("--objects", type=int, default=200)
    p.add_argument("--budget-s", type=float)
    p.add_argument(
        "--max-concurrent", type=int, default=4, help="the service's max_concurrent_queries"
    )
    # child roles
    p.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--client", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--endpoint", help=argparse.SUPPRESS)
    p.add_argument("--connect", help=argparse.SUPPRESS)
    p.add_argument("--map", default="memory:", help=argparse.SUPPRESS)
    p.add_argument("--router", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--bystander", action="store_true", help=argparse.SUPPRESS)
    p.add_argument(
        "--split",
        action="store_true",
        help="building layout: robots in their own process, the map in oxigraph serve, "
        "all through a zenoh router (default: one process serves the map and the robots)",
    )
    p.add_argument(
        "--query-process",
        action="store_true",
        help="the service answers queries in a separate process (ServeOptions.query_process)",
    )
    p.add_argument("--http-port", type=int, help=argparse.SUPPRESS)
    p.add_argument("--config", help=argparse.SUPPRESS)
    p.add_argument("--transport", help=argparse.SUPPRESS)
    p.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.serve:
        return serve(args)
    if args.client:
        return client(args)
    if args.router:
        return router(args.endpoint)
    if args.bystander:
        return bystander()
    clients = args.clients or (4 if args.quick else 16)
    queries = args.queries or (100 if args.quick else 1000)
    budget = args.budget_s or (120.0 if args.quick else 600.0)
    res = run(
        clients=clients,
        queries=queries,
        robots=args.robots,
        objects=args.objects,
        budget_s=budget,
        idle_s=3.0 if args.quick else 10.0,
        concurrent=args.max_concurrent,
        split=args.split,
        query_process=args.query_process,
    )
    print_table(res)
    if args.json:
        args.json.write_text(json.dumps(res, indent=1), encoding="utf-8")
    ok = res["complete"] and res["errors"] == 0 and not starved(res)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
