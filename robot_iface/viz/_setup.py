"""Recorders from command-line options; rendering a stored map alone."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from robot_iface.viz._recorder import SPAWN_PORT, NullRecorder, Recorder, RerunRecorder

__all__ = ["add_rerun_options", "recorder_from_args", "render_map"]


def add_rerun_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--rrd FILE``, ``--rerun-connect ADDR`` and ``--rerun-spawn [PORT]`` to a command
    (``recorder_from_args`` turns them into a recorder)."""
    g = parser.add_argument_group("rerun visualisation")
    g.add_argument("--rrd", type=Path, metavar="FILE", help="record to a rerun .rrd file")
    g.add_argument(
        "--rerun-connect",
        metavar="ADDR",
        help="stream to a running rerun viewer (e.g. rerun+http://127.0.0.1:9876/proxy)",
    )
    g.add_argument(
        "--rerun-spawn",
        nargs="?",
        type=int,
        const=SPAWN_PORT,
        default=None,
        metavar="PORT",
        help=(
            f"start a rerun viewer (listening on 127.0.0.1:PORT, default {SPAWN_PORT}) and "
            "stream to it; it stays open when the command ends"
        ),
    )


def recorder_from_args(args: Any, *, application: str = "artimap") -> Recorder:
    """A recorder for ``--rrd FILE`` / ``--rerun-connect ADDR`` / ``--rerun-spawn``
    (attributes ``rrd``, ``rerun_connect``, ``rerun_spawn`` of ``args``); else a no-op.

    A viewer started by ``--rerun-spawn`` stays open after the command ends (for the person
    watching); its pid is the recorder's ``viewer.pid``.
    """
    rrd = getattr(args, "rrd", None)
    connect = getattr(args, "rerun_connect", None)
    spawn = getattr(args, "rerun_spawn", None)
    if rrd is None and connect is None and not spawn:
        return NullRecorder()
    port = spawn if isinstance(spawn, int) and not isinstance(spawn, bool) else SPAWN_PORT
    return RerunRecorder(
        application,
        rrd=rrd,
        connect=connect,
        spawn=bool(spawn),
        spawn_port=port,
        keep_viewer=True,
    )


def render_map(smap: Any, rrd: Path) -> int:
    """Write a recording of a stored map (objects, handles, models, parts) to ``rrd``.

    Returns the number of objects logged.
    """
    with RerunRecorder("artimap-map", rrd=rrd) as rec:
        rec.set_time(0.0)
        rec.log_map(smap)
    return len(smap.list_objects())
