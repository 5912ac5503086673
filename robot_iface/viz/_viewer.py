"""A rerun viewer process that artimap started: its pid, whether it runs, stopping it.

``rr.spawn`` (rerun-sdk 0.41) returns ``None``: the pid of the viewer it starts is only
returned by the binding underneath it (``rerun_bindings.spawn``), which ``spawn_viewer``
calls. The viewer starts detached, in a session of its own (its pid is its process group),
and the ``rerun`` on the ``PATH`` is usually a Python wrapper that runs the viewer binary
as its child: stopping only the pid would leave that child running, so ``ViewerProcess``
signals the whole group.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["ViewerProcess", "spawn_viewer"]

#: the signals ``ViewerProcess.stop`` sends in turn, each with its grace time (seconds)
_STOP_SIGNALS = ((signal.SIGINT, 2.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0))


@dataclass(frozen=True, slots=True, eq=False)
class ViewerProcess:
    """A viewer process (and the processes of its group) started by artimap.

    Parameters
    ----------
    pid : the process id of the started ``rerun`` executable.
    group : True when the process leads its own process group (a detached viewer):
        ``stop`` then signals every process of the group.
    """

    pid: int
    group: bool = True

    def __post_init__(self) -> None:
        if int(self.pid) <= 1:
            raise ValueError(f"a viewer pid must be > 1 (got {self.pid})")

    @classmethod
    def of(cls, pid: int) -> ViewerProcess:
        """The process ``pid``, as a group when it leads its own process group."""
        try:
            group = os.getpgid(pid) == pid
        except ProcessLookupError:
            group = False
        return cls(int(pid), group)

    def running(self) -> bool:
        """True while the process or (for a group) any process of its group runs.

        A finished child of this process is reaped here; zombies do not count.
        """
        try:
            done, _ = os.waitpid(self.pid, os.WNOHANG)
            if done == self.pid and not self.group:
                return False
        except ChildProcessError:  # not our child, or already reaped
            pass
        return bool(self.members())

    def members(self) -> list[int]:
        """The live (not zombie) pids of the process, or of its group."""
        proc = Path("/proc")
        if not proc.is_dir():  # no procfs: ask the kernel about the group (zombies count)
            try:
                if self.group:
                    os.killpg(self.pid, 0)
                else:
                    os.kill(self.pid, 0)
            except (ProcessLookupError, PermissionError):
                return []
            return [self.pid]
        out = []
        for entry in proc.iterdir():
            if not entry.name.isdigit():
                continue
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue  # gone meanwhile
            # fields after the command name (which may hold spaces): state ppid pgrp ...
            fields = stat.rsplit(")", 1)[-1].split()
            pid, state, pgrp = int(entry.name), fields[0], int(fields[2])
            if state in ("Z", "X"):
                continue
            if pid == self.pid or (self.group and pgrp == self.pid):
                out.append(pid)
        return out

    def stop(self) -> bool:
        """Stop it: SIGINT (the viewer finishes what it writes), then SIGTERM, then SIGKILL,
        each given a few seconds; for a group every process of it is signalled.

        Returns
        -------
        True once nothing of it runs any more.

        Raises
        ------
        ValueError : it is this process, or the group this process is in.
        """
        if self.pid == os.getpid() or (self.group and self.pid == os.getpgrp()):
            raise ValueError(f"refusing to stop this process or its own group (pid {self.pid})")
        for sig, grace_s in _STOP_SIGNALS:
            if not self.running():
                return True
            try:
                if self.group:
                    os.killpg(self.pid, sig)
                else:
                    os.kill(self.pid, sig)
            except ProcessLookupError:
                return True
            t_end = time.monotonic() + grace_s
            while time.monotonic() < t_end:
                if not self.running():
                    return True
                time.sleep(0.05)
        return not self.running()


def spawn_viewer(port: int) -> ViewerProcess | None:
    """Start the ``rerun`` executable on the ``PATH`` as a viewer listening on 127.0.0.1:``port``.

    What ``rr.spawn(port=port, connect=False)`` does (it waits until the viewer listens), but
    the viewer's pid is kept. Returns None when nothing was started: something already
    listens on ``port`` (that viewer is then used and never stopped by artimap), or the
    installed rerun-sdk does not tell the pid.

    Raises
    ------
    ValueError : ``port`` is not a TCP port.
    RuntimeError : the executable could not be started or did not listen.
    """
    if not 0 < int(port) < 65536:
        raise ValueError(f"spawn_port must be a TCP port 1..65535 (got {port})")
    import rerun_bindings

    pid = rerun_bindings.spawn(
        port=int(port),
        # the SDK streams to 127.0.0.1: the viewer need not listen on every interface
        extra_args=["--bind", "127.0.0.1"],
        # what rr.spawn passes: the spawned process is only an app (no first-run prompts)
        extra_env=[("RERUN_APP_ONLY", "true")],
    )
    return ViewerProcess.of(int(pid)) if isinstance(pid, int) and pid > 1 else None
