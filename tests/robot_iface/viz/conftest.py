"""rerun processes in the viz tests: a stand-in ``rerun`` on the PATH, and a check after
every test that no process it started is left running.

Every rerun process these tests start names the test's ``tmp_path`` on its command line
(the stand-in executable lives there and saves there), so a leftover one is found by it.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from robot_iface.viz import ViewerProcess
from tests.robot_iface.viz.helpers import RERUN, FakeRerun, processes_naming, rerun_env


@pytest.fixture
def fake_rerun(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[FakeRerun]:
    """Put a stand-in ``rerun`` first on the PATH (see ``FakeRerun``); stop what it started."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    fake = FakeRerun(bin_dir, tmp_path / "viewer.pid", tmp_path / "spawned.rrd")
    exe = bin_dir / "rerun"
    exe.write_text(
        f'#!/bin/sh\necho $$ > "{fake.pid_file}"\nexec "{RERUN}" "$@" --save "{fake.saved}"\n'
    )
    exe.chmod(0o755)
    for key, value in rerun_env(tmp_path).items():
        monkeypatch.setenv(key, value)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    yield fake
    pid = fake.pid()
    if pid is not None:
        ViewerProcess.of(pid).stop()


@pytest.fixture(autouse=True)
def no_rerun_process_left(tmp_path: Path) -> Iterator[None]:
    """Fail a test that leaves a process it started running (and stop that process)."""
    yield
    left = processes_naming(str(tmp_path))
    for pid in left:
        ViewerProcess(pid, group=False).stop()
    assert not left, f"processes left running by the test: {left}"
