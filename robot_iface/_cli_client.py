"""Clients of a running ``artimap serve`` in the CLI, and the hooks that let the map
commands meet a store the service holds.

- ``artimap query --zenoh ENDPOINT 'SPARQL'``: the ``query`` command (of ``_cli_map``)
  gains ``--zenoh``; without it, a query on an embedded store held by a running service is
  sent to that service (its ``artimap-service.json`` names the endpoints).
- ``artimap open|close|explore OBJECT --zenoh ENDPOINT [--robot ID] [--wait]``, ``--point X
  Y Z`` instead of OBJECT, ``--to F`` (open), and ``artimap cancel TASK``.
- ``artimap map init|import`` on a store a service holds: a clear error naming the service.

The token for tasks comes from ``--token`` or the ``ARTIMAP_TOKEN`` environment variable.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import os
import sys
import urllib.parse
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

from articulation.errors import ArtimapError, InvalidInputError, StoreError

__all__ = ["register"]

Handler = Callable[[argparse.Namespace], int]


def _add_zenoh_client_options(p: argparse.ArgumentParser, *, required: bool) -> None:
    p.add_argument(
        "--zenoh",
        required=required,
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="a running artimap serve's zenoh endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    p.add_argument(
        "--zenoh-config",
        type=Path,
        metavar="FILE",
        help="zenoh config of this client (e.g. user/password for access control)",
    )
    p.add_argument("--prefix", default="artimap", help="the service's key prefix (default artimap)")
    p.add_argument("--timeout", type=float, default=30.0, metavar="S", help="reply timeout, s")


def _client(args: argparse.Namespace, token: str | None = None) -> Any:
    from robot_iface.service import ZenohClient

    return ZenohClient(
        list(args.zenoh),
        token=token,
        config_file=args.zenoh_config,
        prefix=args.prefix,
        timeout_s=args.timeout,
    )


def _service_error(exc: Exception) -> ArtimapError:
    """A service error reply as one CLI error line: ``CODE: message``."""
    return ArtimapError(f"{getattr(exc, 'code', 'error')}: {exc}")


# query ------------------------------------------------------------------------------------
def _print_results(data: dict[str, Any], fmt: str) -> None:
    if fmt == "json" or "results" not in data:
        print(json.dumps(data, indent=2) if fmt == "json" else json.dumps(data))
        return
    names = list(data["head"].get("vars", []))
    rows = [[b.get(n, {}).get("value", "") for n in names] for b in data["results"]["bindings"]]
    if fmt == "csv":
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(names)
        w.writerows(rows)
        sys.stdout.write(out.getvalue())
        return
    widths = [max([len(n), *(len(r[i]) for r in rows)]) for i, n in enumerate(names)]
    print("  ".join(n.ljust(w) for n, w in zip(names, widths, strict=True)))
    for r in rows:
        print("  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)))


def _remote_query(args: argparse.Namespace) -> int:
    from robot_iface.service import ServiceError

    with _client(args) as c:
        try:
            enc, body = c.sparql(args.sparql)
        except ServiceError as exc:
            raise _service_error(exc) from None
    if "json" in enc:
        _print_results(json.loads(body), args.format)
    else:
        sys.stdout.write(body.decode("utf-8"))
    return 0


def _http_query(url: str, args: argparse.Namespace) -> int:
    req = urllib.request.Request(
        url + "/sparql",
        data=urllib.parse.urlencode({"query": args.sparql}).encode(),
        headers={"Accept": "application/sparql-results+json, text/turtle;q=0.9"},
    )
    try:
        with urllib.request.urlopen(req, timeout=60) as resp:
            ctype, body = resp.headers.get("Content-Type", ""), resp.read()
    except urllib.error.HTTPError as exc:
        try:
            data = json.loads(exc.read())
            msg = f"{data['error']}: {data['message']}"
        except (ValueError, KeyError):
            msg = f"HTTP {exc.code}"
        raise InvalidInputError(msg) from None
    if "json" in ctype:
        _print_results(json.loads(body), args.format)
    else:
        sys.stdout.write(body.decode("utf-8"))
    return 0


def _hook_query(parser: argparse.ArgumentParser) -> None:
    original: Handler | None = parser.get_default("handler")
    parser.add_argument(
        "--zenoh",
        action="append",
        default=None,
        metavar="ENDPOINT",
        help="ask a running artimap serve over zenoh instead of opening the store",
    )
    parser.add_argument(
        "--zenoh-config", type=Path, metavar="FILE", help="zenoh config of this client"
    )
    parser.add_argument(
        "--prefix", default="artimap", help="the service's key prefix (with --zenoh)"
    )
    parser.add_argument(
        "--timeout", type=float, default=30.0, metavar="S", help="reply timeout (with --zenoh)"
    )

    def handler(args: argparse.Namespace) -> int:
        if args.zenoh:
            return _remote_query(args)
        from robot_iface.service import find_service

        running = find_service(args.map) if getattr(args, "map", None) else None
        if running is not None and running.get("http"):
            return _http_query(str(running["http"]), args)
        if original is None:  # pragma: no cover
            raise InvalidInputError("no query handler")
        return original(args)

    parser.set_defaults(handler=handler)


def _hook_map(parser: argparse.ArgumentParser) -> None:
    """Writes to a store a running service holds fail with the service's endpoints."""
    sub = next(
        (a for a in parser._actions if isinstance(a, argparse._SubParsersAction)),
        None,
    )
    if sub is None:
        return
    for name in ("init", "import"):
        p = sub.choices.get(name)
        if p is None:
            continue
        original: Handler | None = p.get_default("handler")
        if original is None:
            continue

        def handler(args: argparse.Namespace, original: Handler = original) -> int:
            from robot_iface.service import find_service

            running = find_service(args.map) if getattr(args, "map", None) else None
            if running is not None:
                where = ", ".join(
                    x for x in (running.get("http") or "", *running.get("zenoh", [])) if x
                )
                raise StoreError(
                    f"the map {args.map} is held by artimap serve (pid {running['pid']}, "
                    f"{where or 'no endpoint'}): send SPARQL updates to it (HTTP POST /update "
                    "or zenoh artimap/kb/update with a credential), or stop it first"
                )
            return original(args)

        p.set_defaults(handler=handler)


# tasks ------------------------------------------------------------------------------------
def _add_task_parser(subparsers: Any, action: str, help_text: str) -> None:
    p = subparsers.add_parser(action, help=help_text)
    p.add_argument("object", nargs="?", metavar="OBJECT", help="the object's IRI")
    p.add_argument(
        "--point",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="the object nearest this point (metres, map frame)",
    )
    if action == "open":
        p.add_argument(
            "--to", type=float, metavar="F", help="opening as a fraction of the range (0..1)"
        )
    p.add_argument(
        "--robot", default="sim_robot", metavar="ID", help="robot id (default sim_robot)"
    )
    p.add_argument("--wait", action="store_true", help="wait for the result, showing progress")
    p.add_argument("--token", default=None, help="bearer token (default: $ARTIMAP_TOKEN)")
    _add_zenoh_client_options(p, required=True)
    from robot_iface.viz import add_rerun_options

    add_rerun_options(p)
    p.set_defaults(handler=run_task, task_action=action)


def run_task(args: argparse.Namespace) -> int:
    """Handler of ``artimap open|close|explore``."""
    from robot_iface.service import ServiceError

    if (args.object is None) == (args.point is None):
        raise InvalidInputError("give exactly one of OBJECT and --point X Y Z")
    request: dict[str, Any] = {"action": args.task_action}
    if args.object is not None:
        request["object"] = args.object
    else:
        request["point"] = list(args.point)
    if getattr(args, "to", None) is not None:
        request["to"] = args.to
    token = args.token or os.environ.get("ARTIMAP_TOKEN")
    from robot_iface.viz import recorder_from_args

    with recorder_from_args(args, application="artimap-task") as rec, _client(args, token) as c:
        sub = None
        if rec.enabled:
            sub = _record_robot(c, args.robot, rec)
        try:
            accepted = c.task(args.robot, request)
            if not args.wait:
                print(json.dumps(accepted))
                return 0
            print(f"task {accepted['task']} accepted for {accepted.get('object')}", file=sys.stderr)

            def show(st: dict[str, Any]) -> None:
                prog = st.get("progress")
                bar = "" if prog is None else f" {100 * float(prog):5.1f} %"
                msg = st.get("message") or ""
                print(f"  [{st['status']}]{bar} {msg}", file=sys.stderr)
                rec.log_text(f"[{st['status']}]{bar} {msg}")

            final = c.wait(
                args.robot, accepted["task"], timeout_s=max(args.timeout, 3600.0), on_status=show
            )
        except ServiceError as exc:
            raise _service_error(exc) from None
        finally:
            if sub is not None:
                sub.undeclare()
    print(json.dumps(final))
    return 0 if final.get("status") == "succeeded" else 1


def _record_robot(client: Any, robot: str, rec: Any) -> Any:
    """Record the robot's published state (base and gripper) while a task runs."""
    from robot_iface.service._sim import log_state

    def on_sample(sample: Any) -> None:
        # a state without base or gripper is not drawn
        with contextlib.suppress(ValueError, KeyError, TypeError):
            log_state(rec, json.loads(sample.payload.to_bytes()))

    return client.session.declare_subscriber(f"{client.prefix}/robot/{robot}/state", on_sample)


def run_cancel(args: argparse.Namespace) -> int:
    """Handler of ``artimap cancel``."""
    from robot_iface.service import ServiceError

    token = args.token or os.environ.get("ARTIMAP_TOKEN")
    with _client(args, token) as c:
        try:
            print(json.dumps(c.cancel(args.robot, args.task)))
        except ServiceError as exc:
            raise _service_error(exc) from None
    return 0


def register(subparsers: Any) -> None:
    """Add ``open``, ``close``, ``explore``, ``cancel``; hook ``query`` and ``map``."""
    if "query" in subparsers.choices:
        _hook_query(subparsers.choices["query"])
    if "map" in subparsers.choices:
        _hook_map(subparsers.choices["map"])
    for action, text in (
        ("open", "ask a served robot to open an object (over zenoh)"),
        ("close", "ask a served robot to close an object (over zenoh)"),
        ("explore", "ask a served robot to explore (open while learning) an object"),
    ):
        if action not in subparsers.choices:
            _add_task_parser(subparsers, action, text)
    if "cancel" not in subparsers.choices:
        p = subparsers.add_parser("cancel", help="cancel a task of a served robot")
        p.add_argument("task", metavar="TASK")
        p.add_argument("--robot", default="sim_robot", metavar="ID")
        p.add_argument("--token", default=None, help="bearer token (default: $ARTIMAP_TOKEN)")
        _add_zenoh_client_options(p, required=True)
        p.set_defaults(handler=run_cancel)
