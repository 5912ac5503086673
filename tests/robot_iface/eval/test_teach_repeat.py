"""The ``teach-repeat`` protocol: a smoke run in the simulator, tables from its records."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from robot_iface.cli import main
from robot_iface.eval import get_protocol, write_outputs

pytestmark = [pytest.mark.sim, pytest.mark.slow]


def test_twelve_trials_over_six_objects_and_two_positions() -> None:
    specs = get_protocol("teach-repeat").trial_specs(0)
    assert len(specs) == 12 and len({s.trial_id for s in specs}) == 12
    models = [s.params["model"] for s in specs]
    assert models.count("drawer") == 4
    assert models.count("left_hinge") == 4 and models.count("right_hinge") == 4
    assert {s.params["position"] for s in specs} == {"front", "side"}


def test_smoke_run_and_tables_follow_the_records(tmp_path: Path, capsys) -> None:
    out = tmp_path / "teach"
    code = main(
        ["eval", "--protocol", "teach-repeat", "--out", str(out), "--trials", "1", "--workers", "1"]
    )
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    for key in ("teaching", "recall", "recall_any", "grasp", "manipulation", "repetition"):
        assert set(summary[key]) == {"trials", "successes", "rate"}
    lines = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    assert len(lines) == 1 and lines[0]["status"] == "completed", lines
    result = lines[0]["result"]
    assert summary["teaching"]["trials"] == 1
    assert summary["teaching"]["successes"] == int(result["taught"])
    reps = result["repetitions"]
    assert [r["action"] for r in reps] == ["close", "open"]
    assert summary["repetition"]["trials"] == 2
    assert summary["repetition"]["successes"] == sum(r["success"] for r in reps)
    assert result["model_source"] in ("taught", "learned")
    assert summary["opens_from_reset"] == sum(bool(r["reset_closed"]) for r in reps)
    assert "71 %" in (out / "report.md").read_text()
    # change one repetition by hand: the tables follow
    reps[0]["success"] = not reps[0]["success"]
    (out / "trials.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    summary2, _ = write_outputs("teach-repeat", out)
    assert summary2["repetition"]["successes"] == sum(r["success"] for r in reps)
    assert summary2["repetition"]["successes"] != summary["repetition"]["successes"]


def test_success_bars_are_the_papers_about_the_taught_opening() -> None:
    import numpy as np

    from robot_iface.eval import _teach as protocol
    from robot_iface.skills import _teach as skill

    # the protocol's copy of the taught openings is the skill's
    assert protocol.TAUGHT_DRAWER_M == skill.DRAWER_STROKE_M
    assert abs(protocol.TAUGHT_DOOR_RAD - skill.DOOR_ANGLE_RAD) < 1e-12
    deg = np.radians
    ok = protocol._success
    assert ok("door", "open", deg(90.0)) and ok("door", "open", deg(81.0))
    assert not ok("door", "open", deg(79.0)) and not ok("door", "open", deg(101.0))
    assert ok("door", "close", deg(9.0)) and not ok("door", "close", deg(11.0))
    assert ok("drawer", "open", 0.36) and not ok("drawer", "open", 0.34)
    assert not ok("drawer", "open", 0.46)
    assert ok("drawer", "close", 0.04) and not ok("drawer", "close", 0.06)
