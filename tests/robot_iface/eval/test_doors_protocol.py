"""The ``doors`` protocol: its trials over rooms1's doors, tables from the records, a smoke run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from robot_iface.eval import write_outputs
from robot_iface.eval._doors import SUB_SKILLS, TRIALS_PER_DOOR, RoomDoorsProtocol
from robot_iface.eval._records import TrialRecord
from robot_iface.eval._runner import run_protocol


def test_five_trials_per_door_locked_first_and_seeded() -> None:
    proto = RoomDoorsProtocol()
    specs = proto.trial_specs(0)
    doors = {s.params["door"] for s in specs}
    assert len(doors) == 6 and len(specs) == 6 * TRIALS_PER_DOOR
    assert specs[0].params["door"] == "door_locked" and specs[0].params["locked"] is True
    assert sum(s.params["locked"] for s in specs) == TRIALS_PER_DOOR
    assert {s.params["opens"] for s in specs} == {"push", "pull"}
    again = proto.trial_specs(0)
    assert [s.params for s in again] == [s.params for s in specs]
    assert [s.params for s in proto.trial_specs(1)] != [s.params for s in specs]


def _record(door: str, locked: bool, blocked: bool, opens: str, **res: Any) -> TrialRecord:
    base: dict[str, Any] = {
        "located": True,
        "locked_decided": locked,
        "released": not locked,
        "pushable": None if locked else opens == "push",
        "traversed": opens == "push" and not locked and not blocked,
        "failure_mode": "locked" if locked else ("blocked" if blocked else None),
        "lever_direction": None if locked else "clockwise",
        "lever_true": "clockwise",
        "hinge": "left",
        "hinge_true": "left",
        "doorway_width_m": 0.905,
        "width_true_m": 0.9,
        "max_force_n": 12.0,
        "raw_peak_n": 30.0,
        "limit_n": 20.0,
    }
    base["opens"] = res.pop("opens_decided", None)
    base.update(res)
    params = {"door": door, "locked": locked, "blocked": blocked, "opens": opens}
    return TrialRecord(door, 0, 0, params, "completed", base, None, 1.0)


def test_tables_are_computed_from_the_records() -> None:
    proto = RoomDoorsProtocol()
    records = [
        _record("door_locked", True, False, "push"),
        _record("door_push_left", False, False, "push"),
        _record("door_push_right", False, False, "push", max_force_n=25.0),
        _record("door_blocked", False, True, "push", pushable=True),
    ]
    t = proto.tables(records)
    assert set(t["sub_skills"]) == set(SUB_SKILLS)
    for row in (*t["sub_skills"].values(), t["locked_detected"], t["traversed"], t["overall"]):
        assert set(row) == {"trials", "successes", "rate"}
    assert t["locked_detected"] == {"trials": 1, "successes": 1, "rate": 1.0}
    assert t["traversed"] == {"trials": 2, "successes": 2, "rate": 1.0}
    assert t["blocked_stopped"]["successes"] == 1
    assert t["force_within_limit"] == {"trials": 4, "successes": 3, "rate": 0.75}
    assert t["failure_modes"] == {"blocked": 1, "locked": 1, "none": 2}
    assert t["width_error_cm"]["mean"] == pytest.approx(0.5)
    # a trial changed by hand changes the tables
    records[1] = _record("door_push_left", False, False, "push", traversed=False,
                         failure_mode="not_pushable", pushable=False)  # fmt: skip
    t2 = proto.tables(records)
    assert t2["traversed"]["successes"] == 1
    assert t2["sub_skills"]["decide_pushable"]["successes"] == 2
    assert t2["failure_modes"]["not_pushable"] == 1


def test_pull_doors_count_as_traversed_only_when_driven_through() -> None:
    proto = RoomDoorsProtocol()
    records = [
        _record("door_push_right", False, False, "push"),
        _record("door_pull_left", False, False, "pull", opens_decided="pull", pull_opened=True,
                traversed=True),
        _record("door_pull_right", False, False, "pull", opens_decided="pull", pull_opened=True),
    ]  # fmt: skip
    t = proto.tables(records)
    assert t["pull_opened"] == {"trials": 2, "successes": 2, "rate": 1.0}
    assert t["traversed"] == {"trials": 3, "successes": 2, "rate": pytest.approx(2 / 3)}
    assert t["failure_modes"] == {"none": 2, "opened_not_traversed": 1}
    assert t["sub_skills"]["decide_pushable"]["successes"] == 3
    (target,) = [x for x in proto.targets if x.path[0] == "traversed"]
    text = proto.failure_explanation(target, t, records)
    assert "1 pull-door trials opened but not driven through" in text
    # all driven through: no such explanation
    records[2] = _record("door_pull_right", False, False, "pull", opens_decided="pull",
                         pull_opened=True, traversed=True)  # fmt: skip
    t2 = proto.tables(records)
    assert t2["traversed"]["successes"] == 3
    assert "not driven through" not in proto.failure_explanation(target, t2, records)


def test_force_explanation_names_the_doors_over_the_limit_and_plots(tmp_path: Path) -> None:
    proto = RoomDoorsProtocol()
    records = [
        _record("door_push_right", False, False, "push"),
        _record("door_blocked", False, True, "push", max_force_n=22.5,
                phase_peaks_n={"push": 22.5, "touch": 9.0}),
    ]  # fmt: skip
    t = proto.tables(records)
    (target,) = [x for x in proto.targets if x.path[0] == "force_within_limit"]
    text = proto.failure_explanation(target, t, records)
    assert "`door_blocked` 1 (22.5 N in push)" in text and "door_push_right" not in text
    files = proto.plots(t, records, tmp_path)
    assert [f.name for f in files] == ["doors_per_door.png", "doors_peak_force.png"]
    assert all(f.stat().st_size > 1000 for f in files)


def test_peak_force_per_phase_in_the_tables_and_the_report() -> None:
    proto = RoomDoorsProtocol()
    records = [
        _record("door_push_right", False, False, "push",
                phase_peaks_n={"touch": 8.0, "probe": 9.0, "push": 5.0}),
        _record("door_blocked", False, True, "push", max_force_n=23.0,
                phase_peaks_n={"touch": 7.0, "probe": 23.0, "push": 14.5}),
        _record("door_locked", True, False, "push", phase_peaks_n={"probe": 8.5}),
    ]  # fmt: skip
    t = proto.tables(records)
    phases = t["phase_peak_force_n"]
    assert list(phases) == ["touch", "probe", "push"]  # in the order the phases run
    assert phases["probe"]["n"] == 3 and phases["probe"]["max"] == pytest.approx(23.0)
    assert phases["probe"]["over_limit"] == 1 and phases["push"]["over_limit"] == 0
    assert phases["touch"]["mean"] == pytest.approx(7.5)
    report = proto.report(t, records)
    assert "| `probe` | 3 |" in report and "Peak contact force per phase" in report


@pytest.mark.sim
def test_smoke_run_on_the_locked_door(tmp_path: Path) -> None:
    out = tmp_path / "doors"
    res = run_protocol(RoomDoorsProtocol(), out, trials=1, workers=1)
    assert res is not None
    summary = json.loads((out / "summary.json").read_text())
    assert summary["locked_detected"] == {"trials": 1, "successes": 1, "rate": 1.0}
    assert summary["traversed"]["trials"] == 0
    (line,) = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    assert line["status"] == "completed", line
    r = line["result"]
    assert r["failure_mode"] == "locked" and r["located"] and r["episode_recorded"]
    assert r["max_force_n"] < r["limit_n"]
    report = (out / "report.md").read_text()
    assert "6/6" in report and "Sub-skills" in report
    # the tables follow the records
    r["locked_decided"] = False
    (out / "trials.jsonl").write_text(json.dumps(line) + "\n")
    summary2, _ = write_outputs(RoomDoorsProtocol(), out)
    assert summary2["locked_detected"]["successes"] == 0
