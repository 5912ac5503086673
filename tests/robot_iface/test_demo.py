"""The README's main job, ``artimap demo``, on one drawer: learn, then re-open from memory."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from robot_iface.cli import main

pytestmark = pytest.mark.sim

OBJECT = "drawer_top_left"


def _entities(path: Path) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for chunk in RrdReader(path).store().stream().to_chunks():
        out.setdefault(str(chunk.entity_path), []).extend(chunk.timeline_names)
    return out


def test_demo_learns_then_reopens_from_the_map_and_records(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    store = str(tmp_path / "map")
    rrd = tmp_path / "demo.rrd"
    args = ["demo", "--kitchen", "kitchen1", "--objects", OBJECT, "--map", store, "--json"]

    assert main([*args, "--seed", "0", "--rrd", str(rrd)]) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["kitchen"] == "kitchen1"
    (row,) = first["objects"]
    assert row["object"].endswith("/" + OBJECT)
    assert row["from_memory"] is False
    assert row["explore"] == "succeeded", row
    assert row["learned_model"] == row["true_model"] == "prismatic"
    assert row["model_correct"] is True
    assert abs(row["size_error_pct"]) <= 3.0, row
    # after exploring, the learned object is re-opened and closed from the map alone
    assert row["explore_reopen"] == "succeeded", row
    assert row["reopen"] == "succeeded", row
    assert row["close"] == "succeeded", row
    assert row["failure_mode"] is None, row
    assert row["relearned"] is False
    assert set(row["phase_seconds"]) == {"explore", "reopen_close"}

    ents = _entities(rrd)
    assert any(e.startswith("/map/") for e in ents), sorted(ents)
    assert any("sim_time" in tl for tl in ents.values())
    # the tasks recorded the handle where they grasped it, the handle detector's
    # candidates and the front it used, and the part the re-open reconstructed (points
    # and mesh); the robot (TaskRobot) its force and camera
    for path in (
        f"/detections/handles/{OBJECT}",
        f"/map/kitchen1/{OBJECT}/detected/handles",
        f"/map/kitchen1/{OBJECT}/detected/handles/chosen",
        f"/map/kitchen1/{OBJECT}/detected/fronts",
        f"/map/kitchen1/{OBJECT}/part",
        f"/map/kitchen1/{OBJECT}/part/mesh",
        "/plots/force",
        "/robot/camera/rgb",
        "/robot/cloud",
    ):
        assert path in ents, (path, sorted(ents))
        assert "sim_time" in ents[path], path
    # learning on the time line: observed vs model trajectory, the posterior over the model
    # kinds; the robot's base and gripper; the learned model drawn on its object
    learning = [e for e in ents if e.startswith("/learning/") and OBJECT in e]
    assert any(e.endswith("/observed") for e in learning), sorted(ents)
    assert any(e.endswith("/model") for e in learning), sorted(ents)
    for path in (
        "/plots/posterior/prismatic",
        "/plots/posterior/revolute",
        "/robot/base",
        "/robot/gripper",
    ):
        assert path in ents, (path, sorted(ents))
        assert "sim_time" in ents[path], path
    for path in ("axis", "range", "trajectory"):
        assert f"/map/kitchen1/{OBJECT}/model/{path}" in ents, (path, sorted(ents))

    # The map persisted: a second run on the same store re-opens from memory, no learning.
    assert main([*args, "--seed", "1"]) == 0
    second = json.loads(capsys.readouterr().out)
    (again,) = second["objects"]
    assert again["from_memory"] is True
    assert again["explore"] == "skipped"
    assert again["learned_model"] == "prismatic"
    assert again["relearned"] is False
    # the first run's re-open reconstructed the drawer from the head camera (next to the
    # store)
    assert any((tmp_path / "map.parts").glob("*.cloud.ply"))
    assert again["reopen"] == "succeeded", again
    assert again["close"] == "succeeded", again
    assert again["part_points"] is not None and again["part_points"] >= 30, again


def test_demo_unknown_object_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["demo", "--objects", "no_such_drawer", "--map", str(tmp_path / "m")])
    assert code == 2
    assert "no_such_drawer" in capsys.readouterr().err
