"""Helpers of the viz tests for rerun processes: the rerun CLI, its environment, a
stand-in ``rerun`` on the PATH, and finding processes a test started."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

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
