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


def _open_read_only(store: str, attempts: int = 5) -> Any:
    """A store another process holds, opened read-only. The read-only view is taken from
    the files as they are: when the holder compacts them at that moment (e.g. just after
    it opened the store) the view names a file already gone; it is taken again."""
    import time

    from articulation.errors import StoreError
    from knowledge import SemanticMap

    last: Exception | None = None
    for attempt in range(attempts):
        try:
            return SemanticMap.open(store, create=False, read_only=True, agent="artimap-viz")
        except (RuntimeError, OSError) as exc:  # StoreError is an OSError
            last = exc
            time.sleep(0.2 * (attempt + 1))
    raise StoreError(
        f"could not open the map store {store} read-only while another process holds it "
        f"({attempts} attempts): {last}"
    )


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
        smap = _open_read_only(args.map)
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
