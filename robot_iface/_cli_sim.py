"""``artimap sim show|list``: look at the simulated kitchens."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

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
    show.add_argument(
        "--kitchen", required=True, metavar="NAME", help="shipped kitchen or spec file"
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

    for path in show_kitchen(args.kitchen, args.out, seed=args.seed, renderer=args.renderer):
        print(path)
    return 0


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
