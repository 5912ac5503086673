"""``artimap sim show|list``: look at the simulated kitchens (shipped, or built from a map)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from articulation.errors import InvalidInputError, StoreError

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add the ``sim`` command group."""
    sim = subparsers.add_parser("sim", help="the simulated kitchens and robot")
    sub = sim.add_subparsers(dest="sim_command", metavar="SUBCOMMAND")
    show = sub.add_parser(
        "show",
        help="write RGB and depth PNGs from the robot's start pose and a top view",
        description=(
            "Build a kitchen in the simulator and write rgb.png and depth.png (the robot's "
            "head camera at its start pose) and top.png (seen from above) to DIR."
        ),
    )
    source = show.add_mutually_exclusive_group(required=True)
    source.add_argument("--kitchen", metavar="NAME", help="shipped kitchen or spec file")
    source.add_argument(
        "--map",
        metavar="STORE",
        help="build the kitchen from a semantic map instead (see --kitchen-iri)",
    )
    show.add_argument(
        "--kitchen-iri",
        metavar="IRI",
        help="with --map: the kitchen to build (default: the map's only kitchen)",
    )
    show.add_argument("--out", required=True, metavar="DIR", type=Path, help="output folder")
    show.add_argument("--seed", type=int, default=0, help="seed of the depth noise (default 0)")
    show.add_argument(
        "--renderer", choices=("auto", "egl", "tiny"), default="auto", help="default: auto"
    )
    show.set_defaults(handler=run_show)
    lst = sub.add_parser("list", help="list the shipped kitchens and their objects")
    lst.set_defaults(handler=run_list)
    sim.set_defaults(handler=lambda args: _usage(sim))


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def run_show(args: argparse.Namespace) -> int:
    """Handler of ``artimap sim show``."""
    from robot_iface.sim import show_kitchen

    kitchen: str | Path = args.kitchen
    if args.map is not None:
        kitchen = _kitchen_file_from_map(args.map, args.kitchen_iri, args.out)
        print(kitchen)
    elif args.kitchen_iri is not None:
        raise InvalidInputError("--kitchen-iri needs --map STORE")
    for path in show_kitchen(kitchen, args.out, seed=args.seed, renderer=args.renderer):
        print(path)
    return 0


def _kitchen_file_from_map(store: str, kitchen_iri: str | None, out_dir: Path) -> Path:
    """Build the kitchen from the map and write it as ``out_dir/kitchen.toml``; skipped
    objects are listed on stderr."""
    from knowledge import SemanticMap
    from robot_iface.sim import build_kitchen_from_map, kitchen_to_toml

    try:
        smap = SemanticMap.open(store, create=False, agent="artimap-sim")
    except StoreError as exc:
        if "locked" not in str(exc):
            raise
        smap = SemanticMap.open(store, create=False, read_only=True, agent="artimap-sim")
    with smap:
        if kitchen_iri is None:
            kitchens = [k.iri for k in smap.list_kitchens()]
            if len(kitchens) != 1:
                raise InvalidInputError(
                    f"--kitchen-iri is needed: the map has {len(kitchens)} kitchens "
                    f"({', '.join(kitchens) or 'none'})"
                )
            kitchen_iri = kitchens[0]
        built = build_kitchen_from_map(smap, kitchen_iri)
    for skipped in built.skipped:
        print(f"artimap: note: {skipped.reason}", file=sys.stderr)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "kitchen.toml"
    path.write_text(kitchen_to_toml(built.spec), encoding="utf-8")
    return path


def run_list(args: argparse.Namespace) -> int:
    """Handler of ``artimap sim list``."""
    from robot_iface.sim import kitchen_names, load_kitchen

    for name in kitchen_names():
        kitchen = load_kitchen(name)
        print(f"{name}: {kitchen.description}")
        for obj in kitchen.objects:
            hinge = "" if obj.hinge == "none" else f", hinge {obj.hinge}"
            shiny = ", specular" if obj.handle.specular else ""
            print(
                f"  {obj.object_id}: {obj.kind}{hinge}, {obj.handle.kind} handle{shiny}, "
                f"breakaway {obj.breakaway_force_n():.1f} N"
            )
    return 0
