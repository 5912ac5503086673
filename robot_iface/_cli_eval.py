"""``artimap eval``: replay the seed experiments in simulation and report side by side."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register"]

PROTOCOLS = ("cabinets", "doors", "handles", "teach-repeat")


def register(subparsers: Any) -> None:
    """Add the ``eval`` command."""
    ev = subparsers.add_parser(
        "eval",
        help="run an evaluation protocol and write its report",
        description=(
            "Run an evaluation protocol's trials (each in its own process) and write "
            "DIR/trials.jsonl (one JSON line per trial), DIR/summary.json, DIR/report.md and "
            "DIR/*.png. A crashed trial is recorded as crashed and the run goes on; --resume "
            "continues an interrupted run. Progress and ETA go to stderr."
        ),
    )
    ev.add_argument(
        "--protocol",
        required=True,
        metavar="NAME",
        help=f"protocol to run: {', '.join(PROTOCOLS)}",
    )
    ev.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    ev.add_argument(
        "--trials",
        type=int,
        default=None,
        metavar="N",
        help="an even spread of N trials (default all)",
    )
    ev.add_argument(
        "--workers", type=int, default=1, metavar="N", help="trials run at once (default 1)"
    )
    ev.add_argument("--seed", type=int, default=0, metavar="S", help="run seed (default 0)")
    ev.add_argument(
        "--resume", action="store_true", help="continue the run in DIR (skip recorded trials)"
    )
    ev.add_argument(
        "--report-only",
        action="store_true",
        help="only recompute summary.json, report.md and the plots from DIR/trials.jsonl",
    )
    ev.set_defaults(handler=run_eval)


def run_eval(args: argparse.Namespace) -> int:
    """Handler of ``artimap eval``."""
    from robot_iface.eval import run_protocol, write_outputs

    if args.report_only:
        if not (args.out / "trials.jsonl").exists():
            raise FileNotFoundError(
                f"{args.out / 'trials.jsonl'} does not exist: nothing to report"
            )
        summary, files = write_outputs(args.protocol, args.out)
        print(f"{args.protocol}: {summary['run']['trials']} trials; report: {files[1]}")
        return 0
    result = run_protocol(
        args.protocol,
        args.out,
        trials=args.trials,
        workers=args.workers,
        seed=args.seed,
        resume=args.resume,
    )
    run = result.summary["run"]
    print(
        f"{args.protocol}: {run['trials']} trials ({run['crashed']} crashed, "
        f"{result.ran} run now); report: {result.out_dir / 'report.md'}"
    )
    return 0
