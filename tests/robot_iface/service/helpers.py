"""Shared helpers of the service tests: free ports, a small map, configs, client scripts."""

from __future__ import annotations

import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from articulation import Pose
from knowledge import ArticulatedObjectRecord, HandleRecord, SemanticMap

KITCHEN = "https://w3id.org/artimap/data/kitchen/test"
TOKEN = "test-token-update-and-task"
READ_TOKEN = "test-token-without-rights"


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def object_iri(i: int) -> str:
    return f"https://w3id.org/artimap/data/object/drawer{i}"


def fill_map(smap: SemanticMap, n: int) -> None:
    """``n`` drawers with bar handles in one kitchen, one transaction."""
    records = []
    for i in range(n):
        pose = Pose(np.array([0.5 * i, 1.0, 0.8]), np.array([0.0, 0.0, 0.0, 1.0]))
        records.append(
            ArticulatedObjectRecord(
                object_iri(i),
                "drawer",
                KITCHEN,
                pose,
                np.array([0.5, 0.2, 0.5]),
                label=f"drawer {i}",
            )
        )
        records.append(
            HandleRecord(
                object_iri(i) + "/handle",
                object_iri(i),
                "bar",
                Pose(np.array([0.5 * i + 0.03, 1.0, 0.85]), np.array([0.0, 0.0, 0.0, 1.0])),
            )
        )
    smap.add(*records)


def write_config(path: Path, *, extra: str = "") -> Path:
    path.write_text(
        textwrap.dedent(
            f"""
            [limits]
            query_timeout_s = 2.0
            max_results = 500

            [[credentials]]
            name = "planner"
            token = "{TOKEN}"
            scopes = ["update", "task"]

            [[credentials]]
            name = "viewer"
            token = "{READ_TOKEN}"
            scopes = []
            """
        )
        + extra,
        encoding="utf-8",
    )
    return path


def run_client(code: str, *args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """Run ``code`` in a separate Python process (the client side of a test)."""
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


REPO = Path(__file__).resolve().parents[3]


class ServerProcess:
    """A service process started with ``python -m MODULE ARGS``; stops when stdin closes."""

    def __init__(self, module: str, *args: str, timeout_s: float = 60.0) -> None:
        import json
        import select

        self.proc = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            cwd=REPO,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdout is not None
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout_s)
        line = self.proc.stdout.readline() if ready else ""
        if not line:
            self.stop()
            raise RuntimeError(f"server did not start: {self.stderr}")
        self.info = json.loads(line)

    stderr = ""

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> int:
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)
        if self.proc.stderr is not None:
            self.stderr = self.proc.stderr.read()
        return int(self.proc.returncode)
