"""The ``cabinets`` protocol: the trial plan, tables from records, a one-trial smoke run."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from robot_iface.eval import TrialRecord, TrialSpec, get_protocol, run_protocol, write_outputs
from robot_iface.eval._cabinets import CabinetsProtocol

CABINET_KEYS = (
    "handle_detection",
    "operate_and_learn",
    "re_execute",
    "overall",
    "failure_modes",
    "reprojection",
    "size_error",
    "learning_curve",
)


def test_the_plan_has_104_trials_over_29_objects() -> None:
    specs = get_protocol("cabinets").trial_specs(0)
    assert len(specs) == 104
    assert sum(s.params["kind"] == "drawer" for s in specs) == 41
    assert len({s.params["object"] for s in specs}) == 29
    assert len({s.trial_id for s in specs}) == 104
    assert {s.params["kitchen"] for s in specs[:5]} == {"kitchen1"}
    assert specs[0].seed != specs[1].seed
    assert get_protocol("cabinets").trial_specs(1)[0].seed != specs[0].seed


def _phase(name: str, ok: bool, opening: float, failure: str | None = None) -> dict:
    return {
        "name": name,
        "outcome": "succeeded" if ok else "failed",
        "failure": failure,
        "q_reached": opening,
        "true_max_opening": opening,
        "seconds": 1.0,
        "detail": "",
    }


def _record(i: int, kind: str, **result) -> TrialRecord:
    base = {
        "handle_detected": True,
        "handle_correct": True,
        "true_model": "prismatic" if kind == "drawer" else "revolute",
        "failure_mode": None,
        "reachable": True,
        "phases": [],
    }
    base.update(result)
    return TrialRecord(
        f"o{i}#0", i, i, {"kind": kind, "object": f"o{i}"}, "completed", base, None, 1.0
    )


def _records() -> list[TrialRecord]:
    door = math.radians(80)
    curve = [[0.01, "rigid", 0.01], [0.03, "prismatic", 0.03]]
    return [
        # a drawer learned and re-executed
        _record(
            0, "drawer", learned_model="prismatic", reprojection_m=0.002, reprojection_rad=0.02,
            stroke_error=-0.01, learning_curve=curve,
            phases=[_phase("explore", True, 0.45), _phase("close", True, 0.0),
                    _phase("reopen", True, 0.44), _phase("close_again", True, 0.0)],
        ),
        # a door learned and re-executed
        _record(
            1, "cabinet_door", learned_model="revolute", reprojection_m=0.004,
            reprojection_rad=0.05, radius_error=0.02,
            phases=[_phase("explore", True, door), _phase("close", True, 0.0),
                    _phase("reopen", True, door), _phase("close_again", True, 0.0)],
        ),
        # too heavy
        _record(2, "drawer", failure_mode="too_heavy_at_start",
                phases=[_phase("explore", False, 0.0, "too_heavy_at_start")]),
        # no handle
        _record(3, "cabinet_door", handle_detected=False, handle_correct=False,
                failure_mode="handle_not_found"),
        TrialRecord("o4#0", 4, 4, {"kind": "drawer", "object": "o4"}, "crashed", None, "boom", 1.0),
    ]  # fmt: skip


def test_tables_from_records() -> None:
    proto = get_protocol("cabinets")
    t = proto.tables(_records())
    for key in CABINET_KEYS:
        assert key in t
    assert t["handle_detection"] == {"trials": 5, "successes": 3, "rate": 0.6}
    assert t["operate_and_learn"] == {"trials": 3, "successes": 2, "rate": 2 / 3}
    assert t["re_execute"] == {"trials": 2, "successes": 2, "rate": 1.0}
    assert t["overall"] == {"trials": 5, "successes": 2, "rate": 0.4}
    fm = t["failure_modes"]
    assert fm["too_weak_at_start"]["successes"] == 1 and fm["too_weak_at_start"]["trials"] == 3
    assert fm["handle_detection"]["successes"] == 1 and fm["crashed"]["successes"] == 1
    assert t["beyond_robot"]["trials_too_heavy"] == ["o2#0"]
    assert t["reprojection"]["drawers"]["position_cm"]["mean"] == pytest.approx(0.2)
    assert t["reprojection"]["doors"]["rotation_deg"]["mean"] == pytest.approx(math.degrees(0.05))
    assert t["size_error"]["door_radius_pct"]["mean"] == pytest.approx(2.0)
    assert t["learning_curve"]["drawers"]["1cm"] == {"trials": 1, "successes": 0, "rate": 0.0}
    assert t["learning_curve"]["drawers"]["3cm"]["rate"] == 1.0
    # a missed target is explained from the records, stage by stage
    learn = next(x for x in proto.targets if x.path[0] == "operate_and_learn")
    text = proto.failure_explanation(learn, t, _records())
    assert "too heavy at start (1: `o2#0` at 0.00 m)" in text
    detect = next(x for x in proto.targets if x.path[0] == "handle_detection")
    assert "no detection near the map's handle (1: `o3#0`)" in proto.failure_explanation(
        detect, t, _records()
    )
    # a door that opened only 50 degrees is no success (the paper's bar is 60)
    recs = _records()
    recs[1].result["phases"][0]["true_max_opening"] = math.radians(50)
    assert proto.tables(recs)["operate_and_learn"]["successes"] == 1


class OneDrawer(CabinetsProtocol):
    """The smoke configuration: the protocol's own trial on one light drawer."""

    def trial_specs(self, seed: int) -> list[TrialSpec]:
        return [s for s in super().trial_specs(seed) if s.trial_id == "kitchen1/drawer_top_left#0"]


@pytest.mark.sim
@pytest.mark.slow
def test_smoke_one_trial(tmp_path: Path) -> None:
    out = tmp_path / "cab"
    res = run_protocol(OneDrawer(), out, workers=1)
    summary = json.loads((out / "summary.json").read_text())
    for key in CABINET_KEYS:
        assert key in summary
    for key in ("handle_detection", "operate_and_learn", "re_execute", "overall"):
        assert set(summary[key]) == {"trials", "successes", "rate"}
    rec = res.records[0]
    assert (
        summary["handle_detection"]["trials"] == 1 and rec.trial_id == "kitchen1/drawer_top_left#0"
    )
    assert not rec.crashed, rec.error
    assert rec.result["true_model"] == "prismatic"
    assert [p["name"] for p in rec.result["phases"]][:1] == ["explore"]
    # the table follows the record
    lines = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    lines[0]["result"]["handle_correct"] = not lines[0]["result"]["handle_correct"]
    (out / "trials.jsonl").write_text(json.dumps(lines[0]) + "\n")
    before = summary["handle_detection"]["successes"]
    after = write_outputs(OneDrawer(), out)[0]["handle_detection"]["successes"]
    assert after == 1 - before
    assert "Table III" in (out / "report.md").read_text()


def test_rotation_reprojection_follows_the_model(rng) -> None:
    from scipy.spatial.transform import Rotation

    from robot_iface.eval._cabinets import rotation_reprojection_rad

    axis_point, u = np.array([1.0, 2.0, 0.5]), np.array([0.0, 0.0, 1.0])
    theta = np.linspace(0.0, 1.2, 60)
    pos = axis_point + 0.5 * np.column_stack([np.cos(theta), np.sin(theta), np.zeros(60)])
    grasp = Rotation.from_euler("xyz", [0.3, -1.2, 0.4])
    rots = Rotation.from_rotvec(np.outer(theta, u)) * grasp
    traj = np.column_stack([pos, rots.as_quat()])
    params = {"axis_point": axis_point.tolist(), "axis_direction": u.tolist()}
    assert rotation_reprojection_rad(traj, "revolute", params) < 1e-6
    # a re-grasp half way, holding the handle the other way round: its own offset
    flipped = rots[30:] * Rotation.from_euler("z", np.pi)
    traj2 = np.column_stack([pos, np.vstack([rots[:30].as_quat(), flipped.as_quat()])])
    assert rotation_reprojection_rad(traj2, "revolute", params) < 1e-6
    # a gripper that does not turn with the door is off by about half the swept angle
    still = np.column_stack([pos, np.tile(grasp.as_quat(), (60, 1))])
    assert rotation_reprojection_rad(still, "revolute", params) == pytest.approx(0.3, abs=0.05)
    assert rotation_reprojection_rad(still, "prismatic", {}) < 1e-9
    noisy = Rotation.from_rotvec(rng.normal(0, 0.02, (60, 3))) * grasp
    traj3 = np.column_stack([pos, noisy.as_quat()])
    assert 0.01 < rotation_reprojection_rad(traj3, "prismatic", {}) < 0.06
    assert rotation_reprojection_rad(traj[:2], "revolute", params) is None
