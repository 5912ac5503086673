"""Processes of the fleet and fault tests: ``artimap serve``, ``oxigraph serve``, a zenoh
router. Each runs on loopback on a free port and is stopped (or killed) by the test."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
import urllib.request
from pathlib import Path
from typing import Any

from tests.robot_iface.service.helpers import REPO, free_port

OXIGRAPH = Path(sys.executable).parent / "oxigraph"

__all__ = [
    "OXIGRAPH",
    "REPO",
    "OxigraphServer",
    "Proc",
    "ServeProcess",
    "ZenohRouter",
    "free_port",
]


class Proc:
    """A child process that prints one JSON line when it is ready."""

    def __init__(
        self, argv: list[str], *, timeout_s: float = 120.0, env: dict[str, str] | None = None
    ) -> None:
        self.argv = argv
        # stderr to a file: a chatty child must never block on a full pipe
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 (lives as long as the child)
        self.proc = subprocess.Popen(
            argv,
            cwd=REPO,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            text=True,
            env={**os.environ, **(env or {})},
        )
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout_s)
        line = self.proc.stdout.readline() if ready else ""
        if not line:
            self.kill()
            raise RuntimeError(f"{argv[:4]} did not start: {self.stderr_text()}")
        self.info: dict[str, Any] = json.loads(line)

    def readline(self, timeout_s: float) -> str:
        """The next stdout line ('' at end of output or after ``timeout_s``)."""
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout_s)
        return self.proc.stdout.readline() if ready else ""

    def stderr_text(self) -> str:
        """The last 4000 characters the child wrote on stderr so far."""
        self._stderr.seek(0)
        return self._stderr.read().decode("utf-8", "replace")[-4000:]

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL: no clean-up runs in the child."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=30)

    def stop(self, timeout_s: float = 60.0) -> int:
        """SIGTERM, then SIGKILL after ``timeout_s``; the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()
        return int(self.proc.returncode)


class ServeProcess(Proc):
    """``artimap serve ARGS`` (``python -m robot_iface.cli``)."""

    def __init__(self, *args: str, timeout_s: float = 180.0) -> None:
        super().__init__(
            [sys.executable, "-m", "robot_iface.cli", "serve", *args], timeout_s=timeout_s
        )


class OxigraphServer:
    """``oxigraph serve`` on a free loopback port; ``stop`` and ``start`` keep port and data."""

    def __init__(self, location: Path, port: int | None = None) -> None:
        self.location = location
        self.port = port or free_port()
        self.proc: subprocess.Popen[bytes] | None = None
        self.start()

    @property
    def store(self) -> str:
        return f"sparql+http://127.0.0.1:{self.port}/query"

    def start(self, timeout_s: float = 30.0) -> None:
        self.proc = subprocess.Popen(
            [
                str(OXIGRAPH),
                "serve",
                "--location",
                str(self.location),
                "--bind",
                f"127.0.0.1:{self.port}",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                urllib.request.urlopen(
                    f"http://127.0.0.1:{self.port}/query?query=ASK%7B%7D", timeout=1
                )
                return
            except OSError:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("oxigraph serve did not start") from None
                time.sleep(0.1)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self.proc = None

    def __enter__(self) -> OxigraphServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


ROUTER = """
import json, signal, sys, threading, zenoh
listen, connect, file = json.loads(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3]
cfg = zenoh.Config.from_file(file) if file else zenoh.Config()
cfg.insert_json5("mode", '"router"')
cfg.insert_json5("listen/endpoints", json.dumps(listen))
if connect or file:
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
cfg.insert_json5("scouting/multicast/enabled", "false")
s = zenoh.open(cfg)
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
print(json.dumps({"ready": True, "zid": str(s.info.zid())}), flush=True)
stop.wait()
s.close()
"""


class ZenohRouter(Proc):
    """A zenoh router (a Python zenoh session in router mode) listening on ``endpoint``;
    with ``config_file``, that zenoh config with its listen (and connect) endpoints
    replaced by ``endpoint`` (and ``connect``)."""

    def __init__(
        self,
        endpoint: str | None = None,
        *,
        connect: tuple[str, ...] = (),
        config_file: Path | None = None,
    ) -> None:
        self.endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
        super().__init__(
            [
                sys.executable,
                "-c",
                textwrap.dedent(ROUTER),
                json.dumps([self.endpoint]),
                json.dumps(list(connect)),
                str(config_file or ""),
            ],
            timeout_s=60,
        )

    def __enter__(self) -> ZenohRouter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop(10)


class StubService(Proc):
    """``python -m tests.fleet.robot_stub ARGS`` (a service with stub robots)."""

    def __init__(self, *args: str, timeout_s: float = 120.0) -> None:
        super().__init__(
            [sys.executable, "-m", "tests.fleet.robot_stub", *args], timeout_s=timeout_s
        )

    def stop_stats(self) -> dict[str, Any]:
        """SIGTERM; the stats line the stub prints when it stops."""
        self.stop(60)
        assert self.proc.stdout is not None
        lines = [ln for ln in self.proc.stdout.read().splitlines() if ln.startswith("{")]
        assert lines, self.stderr_text()
        stats: dict[str, Any] = json.loads(lines[-1])
        return stats


def wait_through_drops(client: Any, robot: str, task: str, *, timeout_s: float) -> dict[str, Any]:
    """``ZenohClient.wait`` that survives link drops: while no reply comes (the link is
    down), ask again until ``timeout_s``; returns the final status."""
    from articulation.errors import RobotLinkError

    deadline = time.monotonic() + timeout_s
    drops = 0
    while True:
        try:
            final: dict[str, Any] = client.wait(
                robot, task, timeout_s=max(1.0, deadline - time.monotonic())
            )
            final["_drops"] = drops
            return final
        except RobotLinkError:
            drops += 1
            if time.monotonic() > deadline:
                raise
            time.sleep(0.3)
