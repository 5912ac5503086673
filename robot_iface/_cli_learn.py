"""``artimap learn FILE``: fit and select an articulation model for a recorded trajectory."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from articulation import NoiseModel, load_trajectory, select_model

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add the ``learn`` command."""
    p = subparsers.add_parser(
        "learn",
        help="learn an articulation model (rigid, prismatic, revolute) from a trajectory file",
        description=(
            "Fit rigid, prismatic and revolute models to a trajectory (Sturm whitespace log "
            "with 3, 7 or 9 columns, or CSV with header x,y,z[,qx,qy,qz,qw] and optional t "
            "first) and select one by BIC."
        ),
    )
    p.add_argument("file", metavar="FILE", help="trajectory file")
    p.add_argument(
        "--sigma-position",
        type=float,
        default=0.005,
        metavar="M",
        help="position noise, metres (default 0.005)",
    )
    p.add_argument(
        "--sigma-orientation",
        type=float,
        default=0.035,
        metavar="RAD",
        help="orientation noise, radians (default 0.035)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the MLESAC sampler (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handler of ``artimap learn``."""
    noise = NoiseModel(args.sigma_position, args.sigma_orientation)
    trajectory = load_trajectory(args.file)
    sel = select_model(trajectory, noise=noise, rng=np.random.default_rng(args.seed))
    if args.json:
        print(json.dumps(sel.to_json()))
        return 0
    best = sel.best
    unit = "rad" if best.kind == "revolute" else "m"
    lo, hi = sel.configuration_range
    post = ", ".join(f"{k} {v:.3f}" for k, v in sel.posterior.items())
    print(f"model: {best.kind} (posterior {sel.posterior[best.kind]:.3f}; {post})")
    print(
        f"poses: {sel.n_poses}, inliers {100 * sel.inlier_ratio:.1f} %, "
        f"columns {trajectory.shape[1]}"
    )
    for name, value in best.parameters().items():
        if isinstance(value, list):
            text = "[" + ", ".join(f"{v:.4f}" for v in value) + "]"
        else:
            text = f"{value:.4f}"
        print(f"{name}: {text}")
    extra = f" ({math.degrees(lo):.1f} .. {math.degrees(hi):.1f} deg)" if unit == "rad" else ""
    if best.kind != "rigid":
        print(f"configuration range: {lo:.4f} .. {hi:.4f} {unit}{extra}")
    return 0
