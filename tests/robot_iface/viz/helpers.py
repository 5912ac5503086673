"""Helpers of the viz tests for rerun processes: the rerun CLI, its environment, a
stand-in ``rerun`` on the PATH, and finding processes a test started."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from robot_iface.viz import ViewerProcess

#: the rerun CLI (viewer and server) of the installed rerun-sdk: a Python wrapper that
#: runs the viewer binary as its child
RERUN = Path(sys.executable).with_name("rerun")


def rerun_env(tmp_path: Path) -> dict[str, str]:
    """The environment for a rerun process: its first-run files kept out of the user's home."""
    return {**os.environ, "HOME": str(tmp_path), "XDG_CONFIG_HOME": str(tmp_path / "cfg")}


def processes_naming(text: str) -> list[int]:
    """Live (not zombie) pids whose command line holds ``text``, this process excepted."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (entry / "stat").read_text().rsplit(")", 1)[-1].split()[0]
        except OSError:
            continue
        if text in cmdline and state not in ("Z", "X"):
            out.append(int(entry.name))
    return out


@dataclass(frozen=True)
class FakeRerun:
    """A ``rerun`` on the PATH that records its pid and runs the real CLI saving what it
    receives to ``saved`` (no window: the tests have no display)."""

    bin_dir: Path
    pid_file: Path
    saved: Path

    def pid(self) -> int | None:
        """The pid of the last start, or None if it never started."""
        text = self.pid_file.read_text().strip() if self.pid_file.exists() else ""
        return int(text) if text else None


def free_port() -> int:
    """A free TCP port on 127.0.0.1."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def listening(port: int) -> bool:
    """True when something accepts connections on 127.0.0.1:``port``."""
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


@contextmanager
def rerun_server(tmp_path: Path, saved: Path, timeout_s: float = 60.0) -> Iterator[int]:
    """The real rerun CLI as a gRPC server on 127.0.0.1 saving what it receives to ``saved``;
    yields its port once it listens. On exit it is stopped with the binary it runs (its
    own process group)."""
    port = free_port()
    proc = subprocess.Popen(
        [str(RERUN), "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=rerun_env(tmp_path),
        start_new_session=True,
    )
    server = ViewerProcess(proc.pid)
    try:
        t_end = time.monotonic() + timeout_s
        while not listening(port):
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else b""
            assert time.monotonic() < t_end, f"the rerun server did not listen on {port}"
            time.sleep(0.1)
        yield port
    finally:
        stopped = server.stop()
        proc.poll()
        if proc.stderr:
            proc.stderr.close()
        assert stopped, f"the rerun server (pid {proc.pid}) did not stop"
