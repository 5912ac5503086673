"""A viewer the recorder spawns is the recorder's: it is stopped on close, with every
process of it (the ``rerun`` wrapper and the viewer binary it runs), even when it ignores
Ctrl-C; one kept open (``keep_viewer``) runs until stopped; one already listening is used
and never stopped."""

from __future__ import annotations

import gc
import os
import time
from pathlib import Path

import numpy as np
import pytest

from articulation import Pose
from robot_iface.viz import RerunRecorder, ViewerProcess
from tests.robot_iface.viz.helpers import FakeRerun, free_port, processes_naming, rerun_server

Q0 = np.array([0.0, 0.0, 0.0, 1.0])


def _wait_members(viewer: ViewerProcess, n: int, timeout_s: float = 30.0) -> list[int]:
    """The viewer's processes once there are ``n`` of them (the wrapper starts the binary)."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        members = viewer.members()
        if len(members) >= n:
            return members
        time.sleep(0.1)
    raise AssertionError(f"the viewer group has {viewer.members()}, wanted {n} processes")


@pytest.mark.parametrize("ctrl_c", ["handled", "ignored"])
def test_a_spawned_viewer_is_stopped_when_the_recorder_closes(
    fake_rerun: FakeRerun, tmp_path: Path, ctrl_c: str
) -> None:
    if ctrl_c == "ignored":
        # a viewer that ignores SIGINT (started from a shell without job control): the
        # wrapper never passes Ctrl-C on, so only stopping the whole group stops the binary
        exe = fake_rerun.bin_dir / "rerun"
        exe.write_text(exe.read_text().replace("#!/bin/sh\n", "#!/bin/sh\ntrap '' INT\n"))
    with RerunRecorder("test", spawn=True, spawn_port=free_port()) as rec:
        assert rec.viewer is not None, "the recorder keeps the viewer it started"
        assert rec.viewer.pid == fake_rerun.pid()
        assert rec.viewer.group, "a spawned viewer leads its own process group"
        members = _wait_members(rec.viewer, 2)  # the wrapper and the viewer binary
        rec.log_detections([Pose(np.array([1.0, 0.0, 0.7]), Q0)])
    assert not rec.viewer.running()
    assert not [pid for pid in members if pid in processes_naming(str(tmp_path))]
    assert processes_naming(str(tmp_path)) == []


def test_a_recorder_never_closed_stops_its_viewer_when_collected(
    fake_rerun: FakeRerun, tmp_path: Path
) -> None:
    rec = RerunRecorder("test", spawn=True, spawn_port=free_port())
    viewer = rec.viewer
    assert viewer is not None
    _wait_members(viewer, 2)
    del rec
    gc.collect()
    assert not viewer.running()
    assert processes_naming(str(tmp_path)) == []


def test_a_kept_viewer_runs_after_close_until_stopped(
    fake_rerun: FakeRerun, tmp_path: Path
) -> None:
    with RerunRecorder("test", spawn=True, spawn_port=free_port(), keep_viewer=True) as rec:
        assert rec.viewer is not None
        _wait_members(rec.viewer, 2)
    assert rec.viewer.running(), "keep_viewer: the viewer stays open for the person watching"
    assert rec.viewer.stop()
    assert processes_naming(str(tmp_path)) == []


def test_a_viewer_already_listening_is_used_and_left_alone(
    fake_rerun: FakeRerun, tmp_path: Path
) -> None:
    with rerun_server(tmp_path, tmp_path / "theirs.rrd") as port:
        theirs = [pid for pid in processes_naming(str(tmp_path)) if ViewerProcess.of(pid).group]
        assert len(theirs) == 1
        with RerunRecorder("test", spawn=True, spawn_port=port) as rec:
            assert rec.viewer is None, "nothing was started: the listening viewer is used"
        assert fake_rerun.pid() is None, "the rerun on the PATH was not run"
        assert ViewerProcess(theirs[0]).running(), "a viewer it did not start is not stopped"
    assert processes_naming(str(tmp_path)) == []


def test_viewer_process_rejects_a_bad_pid() -> None:
    with pytest.raises(ValueError, match="pid must be > 1"):
        ViewerProcess(1)
    with pytest.raises(ValueError, match="refusing to stop"):
        ViewerProcess(os.getpid(), group=False).stop()
    with pytest.raises(ValueError, match=r"refusing to stop|pid must be > 1"):
        ViewerProcess(os.getpgrp()).stop()  # (a runner that is pid 1 leads group 1)
    with pytest.raises(ValueError, match="TCP port"):
        RerunRecorder("x", spawn=True, spawn_port=70000)
