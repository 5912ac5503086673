"""The ``artimap`` command: parses arguments and calls plain functions.

Each command group lives in its own ``robot_iface._cli_<group>`` module, which adds its
sub-parsers in ``register(subparsers)`` and sets ``handler`` on them. A handler takes the
parsed namespace and returns the exit code. Every ``ArtimapError`` (and ``OSError``) that
reaches here becomes one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence

from articulation.errors import ArtimapError

__all__ = ["build_parser", "main"]

#: The command modules, in the order their commands appear in ``--help``.
COMMAND_MODULES: tuple[str, ...] = (
    "learn",
    "map",
    "sim",
    "serve",
    "client",
    "viz",
    "eval",
    "demo",
    "scan",
)

Handler = Callable[[argparse.Namespace], int]


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser of ``artimap``."""
    parser = argparse.ArgumentParser(
        prog="artimap",
        description="Semantic maps for robots that open doors and drawers and remember how.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"robot_iface._cli_{name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``artimap`` with ``argv`` (default: ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return handler(args)
    except (ArtimapError, OSError) as exc:
        print(f"artimap {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"artimap {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
