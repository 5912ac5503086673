"""``artimap viz --map STORE --rrd FILE``: render a stored map in rerun."""

from __future__ import annotations

import argparse
from typing import Any

from knowledge import DEFAULT_STORE

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add the ``viz`` command."""
    from robot_iface.viz import add_rerun_options

    p = subparsers.add_parser(
        "viz",
        help="render a stored map (objects, handles, models, parts) in rerun",
        description=(
            "Log every object of the map with its handles, current model and latest "
            "reconstructed part (placed at the object's current configuration)."
        ),
    )
    p.add_argument("--map", default=DEFAULT_STORE, metavar="STORE", help=f"default {DEFAULT_STORE}")
    add_rerun_options(p)
    p.set_defaults(handler=run_viz)


def run_viz(args: argparse.Namespace) -> int:
    """Handler of ``artimap viz``."""
    from articulation.errors import InvalidInputError, StoreError
    from knowledge import SemanticMap
    from robot_iface.viz import recorder_from_args

    if args.rrd is None and args.rerun_connect is None and not args.rerun_spawn:
        raise InvalidInputError("give --rrd FILE, --rerun-connect ADDR or --rerun-spawn")
    try:
        smap = SemanticMap.open(args.map, create=False, agent="artimap-viz")
    except StoreError as exc:
        if "locked" not in str(exc):
            raise
        # the store retries a read-only view taken while the holder compacts its files
        smap = SemanticMap.open(args.map, create=False, read_only=True, agent="artimap-viz")
    with smap, recorder_from_args(args, application="artimap-map") as rec:
        rec.set_time(0.0)
        objects = smap.list_objects()
        rec.log_map(smap)
    viewer = getattr(rec, "viewer", None)
    spawned = f"a spawned viewer (pid {viewer.pid}, left open)" if viewer else "a viewer"
    targets = [str(t) for t in (args.rrd, args.rerun_connect) if t is not None]
    if args.rerun_spawn:
        targets.append(spawned)
    print(f"{len(objects)} objects -> {', '.join(targets)}")
    return 0
