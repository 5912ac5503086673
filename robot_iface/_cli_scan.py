"""``artimap scan``: scan a simulated kitchen from the robot's start pose into the map.

Builds the kitchen's simulated robot, sweeps its head over the room
(``robot_iface.skills._scan.scan_room``: fronts fused from a few RGB-D frames, handles
detected on them) and writes one object per handle found, with its handle, to the map
(IRIs ``<kitchen>/scan/object<i>``; the kitchen IRI is the one ``artimap serve --sim`` and
``artimap demo`` use). With ``--replace-prior`` the kitchen's objects no scan wrote (a
spec-written prior, with their handles, models and episodes) are removed first, so the
skills start from the scanned prior alone. Nothing is written (and nothing removed) when
the scan finds no handle.

Prints one line per individual front and per object found (or one JSON object with
``--json``) and a summary; progress (one line per captured frame) goes to stderr.

Exit codes: 0 objects written; 1 the scan found no handle (the map is unchanged);
2 an error (unknown kitchen, a store that cannot be opened, e.g. one held by
``artimap serve``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any, cast

from articulation.errors import StoreError
from knowledge import DEFAULT_STORE, SemanticMap

__all__ = ["register", "run_scan", "scan_payload"]

#: Provenance of the scan's writes.
ROBOT_NAME = "artimap-scan"


def register(subparsers: Any) -> None:
    """Add the ``scan`` command."""
    p = subparsers.add_parser(
        "scan",
        help="scan a simulated kitchen's fronts and handles into the map (the prior)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--sim", required=True, metavar="KITCHEN", help="shipped kitchen or spec file")
    p.add_argument(
        "--map",
        default=DEFAULT_STORE,
        metavar="STORE",
        help=f"the map: a directory, 'memory:' or a SPARQL endpoint (default {DEFAULT_STORE})",
    )
    p.add_argument(
        "--replace-prior",
        action="store_true",
        help="remove the kitchen's spec-written objects first (earlier scans are kept)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the simulator (depth noise)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=run_scan)


class _Progress:
    """A robot that reports each captured frame on stderr (``scan_room`` uses only
    ``base_pose``, ``point_head`` and ``capture``; the rest is passed through)."""

    def __init__(self, robot: Any, report: Callable[[str], None]) -> None:
        self._robot = robot
        self._report = report
        self._t0 = time.monotonic()
        self.frames = 0

    def capture(self) -> Any:
        frame = self._robot.capture()
        self.frames += 1
        self._report(f"frame {self.frames} captured ({time.monotonic() - self._t0:.1f} s)")
        return frame

    def __getattr__(self, name: str) -> Any:
        return getattr(self._robot, name)


def _open_map(store: str) -> SemanticMap:
    try:
        return SemanticMap.open(store, agent=ROBOT_NAME)
    except StoreError as exc:
        if "lock" in str(exc).lower():
            raise StoreError(
                f"the map store {store} is in use by another process (e.g. `artimap serve "
                f"--map {store}`); a scan writes the map, so stop that process first, or scan "
                f"into another store (--map DIR or memory:) ({exc})"
            ) from exc
        raise


def _xyz(values: Iterable[float]) -> list[float]:
    return [round(float(v), 4) for v in values]


def scan_payload(
    smap: SemanticMap,
    kitchen: str,
    *,
    seed: int = 0,
    replace_prior: bool = False,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Scan the simulated ``kitchen`` from the robot's start pose and write the result to
    ``smap`` (nothing when no handle is found).

    Parameters
    ----------
    smap : the map to write into (open, initialised).
    kitchen : a shipped kitchen's name or a spec file path.
    seed : seed of the simulator.
    replace_prior : remove the kitchen's spec-written objects before writing.
    progress : called with one line per captured frame.

    Returns
    -------
    dict : the ``--json`` payload: ``kitchen``, ``kitchen_iri``, ``store``, ``frames``,
        ``seconds``, ``fronts`` (each ``centre``, ``normal`` (3,) world frame, metres;
        ``width``, ``height`` m), ``objects`` (each ``iri``, ``kind``, ``label``,
        ``position`` of the front's centre, ``size`` (width, height, depth) m and
        ``handle``: ``iri``, ``kind``, ``position`` of the grasp point, ``specular``,
        ``length`` m), ``removed`` (IRIs of the spec-written objects removed) and
        ``written`` (whether anything was written).
    """
    from knowledge import DATA
    from robot_iface.service._sim import entity_safe
    from robot_iface.sim import SimConfig, SimRobot, load_kitchen
    from robot_iface.skills._scan import scan_room, write_scan

    spec = load_kitchen(kitchen)  # an unknown kitchen fails here, before the simulator
    kitchen_iri = str(DATA[entity_safe(kitchen)])
    t0 = time.monotonic()
    with SimRobot(SimConfig(kitchen=spec, seed=seed)) as sim:
        robot = _Progress(sim, progress or (lambda line: None))
        result = scan_room(cast(Any, robot), smap, kitchen_iri, robot_name=ROBOT_NAME, write=False)
    removed: list[str] = []
    if result.objects:
        removed = write_scan(
            smap,
            result.objects,
            kitchen_iri,
            robot_name=ROBOT_NAME,
            replace_prior=replace_prior,
        )
    fronts = [
        {
            "centre": _xyz(f.X_world_plane.position),
            "normal": _xyz(f.normal),
            "width": round(float(f.extent[0]), 4),
            "height": round(float(f.extent[1]), 4),
        }
        for f in result.fronts
    ]
    objects = []
    for o in result.objects:
        rec, h = o.record, o.handle
        assert rec.pose is not None and rec.size is not None and h.pose is not None
        objects.append(
            {
                "iri": rec.iri,
                "kind": rec.kind,
                "label": rec.label,
                "position": _xyz(rec.pose.position),
                "size": _xyz(rec.size),
                "handle": {
                    "iri": h.iri,
                    "kind": h.kind,
                    "position": _xyz(h.pose.position),
                    "specular": h.specular,
                    "length": None if h.length is None else round(float(h.length), 4),
                },
            }
        )
    return {
        "kitchen": spec.name,
        "kitchen_iri": kitchen_iri,
        "store": smap.store,
        "frames": len(result.frames),
        "seconds": round(time.monotonic() - t0, 1),
        "fronts": fronts,
        "objects": objects,
        "removed": removed,
        "written": bool(result.objects),
    }


def run_scan(args: argparse.Namespace, *, smap: SemanticMap | None = None) -> int:
    """Handler of ``artimap scan``; ``smap`` (not closed) instead of opening ``args.map``."""
    from robot_iface.sim import load_kitchen

    load_kitchen(args.sim)  # validate before touching the store
    own = smap is None
    the_map = _open_map(args.map) if smap is None else smap
    try:

        def progress(line: str) -> None:
            print(f"artimap scan: {line}", file=sys.stderr, flush=True)

        progress(f"scanning {args.sim} (seed {args.seed}) ...")
        payload = scan_payload(
            the_map,
            args.sim,
            seed=args.seed,
            replace_prior=args.replace_prior,
            progress=progress,
        )
    finally:
        if own:
            the_map.close()
    if args.json:
        print(json.dumps(payload))
    else:
        _print_lines(payload)
    if not payload["written"]:
        print(
            f"artimap scan: no handle found in {args.sim}: nothing written, the map is unchanged",
            file=sys.stderr,
        )
        return 1
    return 0


def _fmt(v: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:.3f}" for x in v) + ")"


def _print_lines(payload: dict[str, Any]) -> None:
    for i, f in enumerate(payload["fronts"]):
        print(f"front  {i:<3} {f['width']:.2f} x {f['height']:.2f} m  centre {_fmt(f['centre'])}")
    for o in payload["objects"]:
        h = o["handle"]
        shiny = " specular" if h["specular"] else ""
        print(
            f"object {o['iri'].rsplit('/', 1)[-1]:<9} {o['kind']:12} "
            f"{o['size'][0]:.2f} x {o['size'][1]:.2f} m  centre {_fmt(o['position'])}  "
            f"handle {h['kind']}{shiny} {h['length'] or 0.0:.2f} m at {_fmt(h['position'])}"
        )
    removed = len(payload["removed"])
    print(
        f"{payload['kitchen']}: {payload['frames']} frames, {len(payload['fronts'])} fronts, "
        f"{len(payload['objects'])} objects with handles "
        + ("written" if payload["written"] else "found, nothing written")
        + f" to {payload['store']} as {payload['kitchen_iri']}/scan/"
        + (f"; {removed} spec-written objects removed" if removed else "")
        + f" ({payload['seconds']:.1f} s)"
    )
