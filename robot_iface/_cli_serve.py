"""``artimap serve``: hold the map (and optionally a simulated robot) and serve it.

Serves SPARQL over zenoh and HTTP (``--http HOST:PORT``), map-change events, robot tasks and
robot state over zenoh. Prints one JSON line ``{"ready": true, ...}`` on stdout once it
serves, then runs until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from knowledge import DEFAULT_STORE

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add the ``serve`` command."""
    p = subparsers.add_parser(
        "serve",
        help="serve the map (SPARQL over zenoh and HTTP) and a robot's tasks",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--map",
        default=DEFAULT_STORE,
        metavar="STORE",
        help=f"the map: directory, 'memory:' or sparql+http://... (default {DEFAULT_STORE})",
    )
    p.add_argument(
        "--zenoh-listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    p.add_argument(
        "--zenoh-connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="zenoh endpoint (router or peer) to connect to (repeatable)",
    )
    p.add_argument("--zenoh-mode", choices=("peer", "router", "client"), default="peer")
    p.add_argument(
        "--zenoh-multicast", action="store_true", help="enable multicast scouting (off by default)"
    )
    p.add_argument("--no-zenoh", action="store_true", help="serve HTTP only")
    p.add_argument("--http", metavar="HOST:PORT", help="serve the SPARQL 1.1 protocol over HTTP")
    p.add_argument(
        "--robot-only",
        action="store_true",
        help="do not answer the map's zenoh keys (kb/sparql, kb/update): for robot processes "
        "on a map that one map service serves (each answerer would apply an update)",
    )
    p.add_argument(
        "--query-process",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="answer SPARQL queries in a separate process from a replica of the map (embedded "
        "or memory maps), so a saturating query load cannot stall the robot's threads here "
        "(default: on with --sim)",
    )
    p.add_argument("--sim", metavar="KITCHEN", help="serve a simulated robot in this kitchen")
    p.add_argument("--robot-id", default="sim_robot", metavar="ID", help="default: sim_robot")
    p.add_argument("--seed", type=int, default=0, help="simulator seed (default 0)")
    p.add_argument(
        "--config", type=Path, metavar="FILE", help="service config (TOML): credentials, limits"
    )
    from robot_iface.viz import add_rerun_options

    add_rerun_options(p)
    p.set_defaults(handler=run_serve)


def run_serve(args: argparse.Namespace) -> int:
    """Handler of ``artimap serve``."""
    from robot_iface.service import ServeOptions, Service, load_config
    from robot_iface.viz import recorder_from_args

    if args.no_zenoh and not args.http:
        print("artimap serve: error: with --no-zenoh, --http is needed", file=sys.stderr)
        return 2
    config = load_config(args.config)
    options = ServeOptions(
        map=args.map,
        zenoh_listen=tuple(args.zenoh_listen),
        zenoh_connect=tuple(args.zenoh_connect),
        zenoh_mode=args.zenoh_mode,
        zenoh=not args.no_zenoh,
        multicast=args.zenoh_multicast,
        http=args.http,
        robot_id=args.robot_id,
        config=config,
        serve_map=not args.robot_only,
        query_process=bool(args.sim) if args.query_process is None else args.query_process,
    )
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    recorder = recorder_from_args(args, application="artimap-serve")
    with recorder, Service(options) as service:
        recorder.log_map(service.map)
        service.add_listener(lambda _events: recorder.log_map(service.map))
        sim = None
        web = None
        if args.sim:
            from robot_iface.service._sim import attach_sim

            sim = attach_sim(
                service, args.sim, robot_id=args.robot_id, seed=args.seed, recorder=recorder
            )
            from robot_iface.service._sim import sim_object_iri
            from robot_iface.service._web import mount_operator

            # objects taught on the page go to the served kitchen (IRIs as the demo's)
            web = mount_operator(service, sim, kitchen=sim_object_iri(args.sim))
        ready = {"ready": True, **service.endpoints, "robot": args.robot_id if args.sim else None}
        if web is not None and service.http is not None:
            ready["operator"] = service.http.url + "/"
        print(json.dumps(ready), flush=True)
        try:
            stop.wait()
        finally:
            if web is not None:
                web.close()
            if sim is not None:
                service.close()  # stop tasks before the simulator goes away
                sim.close()
    return 0
