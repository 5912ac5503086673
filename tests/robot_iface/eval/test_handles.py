"""The ``handles`` protocol: a smoke run in the simulator, tables from its records."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from articulation import Pose
from robot_iface.cli import main
from robot_iface.eval import front_from_prior, get_protocol, refine_front, write_outputs
from robot_iface.eval._handles import grid_base_pose, match_detection

pytestmark = pytest.mark.sim


def test_grid_has_54_measurements_per_condition() -> None:
    specs = get_protocol("handles").trial_specs(0)
    assert len(specs) == 108 and len({s.trial_id for s in specs}) == 108
    spec = [s for s in specs if s.params["handle"] == "kitchen5/drawer_top"]
    assert len(spec) == 27
    assert {(s.params["distance_m"], s.params["lateral_m"]) for s in spec} == {
        (d, lat) for d in (0.9, 1.15, 1.4) for lat in (-0.35, 0.0, 0.35)
    }
    X = Pose.from_xyz_rpy((1.0, 3.0, 0.8), (0.0, 0.0, -np.pi / 2))  # front faces -y
    x, y, yaw = grid_base_pose(X, 1.0, 0.35)
    assert (x, y) == pytest.approx((1.35, 2.0))
    assert yaw == pytest.approx(np.arctan2(1.0, -0.35))  # the base faces the handle


def test_matching_and_front_refinement(rng: np.random.Generator) -> None:
    X = Pose.from_xyz_rpy((1.0, 3.0, 0.8), (0.0, 0.0, -np.pi / 2))
    ok, plane, depth, _ = match_detection(X, X.position + np.array([0.02, -0.05, 0.0]))
    assert ok and plane == pytest.approx(0.02) and depth == pytest.approx(0.05)
    assert not match_detection(X, X.position + np.array([0.0, 0.0, 0.04]))[0]
    # a front at y = 3.0 seen with noise, a handle 4 cm out; the prior is 3 cm and 2 deg off
    yz = rng.uniform([-0.3, -0.2], [0.3, 0.2], (3000, 2))
    pts = np.column_stack([1.0 + yz[:, 0], 3.0 + rng.normal(0, 0.002, 3000), 0.8 + yz[:, 1]])
    bar = np.column_stack([np.linspace(0.9, 1.1, 200), np.full(200, 2.96), np.full(200, 0.85)])
    X_prior = Pose.from_xyz_rpy((1.01, 2.97, 0.8), (0.0, 0.0, -np.pi / 2 + np.radians(2)))
    size = (0.6, 0.4, 0.5)
    assert abs(front_from_prior(X_prior, size).offset - (-3.0)) > 0.02
    front = refine_front(X_prior, size, np.vstack([pts, bar]))
    assert front.normal @ np.array([0.0, -1.0, 0.0]) > np.cos(np.radians(0.5))
    assert front.offset == pytest.approx(-3.0, abs=0.002)
    assert refine_front(X_prior, size, pts[:10]).offset == front_from_prior(X_prior, size).offset


def test_smoke_run_and_tables_follow_the_records(tmp_path: Path, capsys) -> None:
    out = tmp_path / "handles"
    code = main(
        ["eval", "--protocol", "handles", "--out", str(out), "--trials", "2", "--workers", "2"]
    )
    assert code == 0, capsys.readouterr().err
    assert "eval handles [" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    for key in ("detection", "verification", "confusion", "position_error", "kind", "per_handle"):
        assert key in summary
    for cond in ("specular", "non_specular", "all"):
        assert set(summary["detection"][cond]) == {"trials", "successes", "rate"}
    assert summary["detection"]["all"]["trials"] == 2
    lines = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    assert len(lines) == 2 and all(x["status"] == "completed" for x in lines)
    specular = [x for x in lines if x["result"]["specular"]]
    assert len(specular) == 1  # the spread covers both conditions
    found = summary["detection"]["specular"]["successes"]
    assert found == int(specular[0]["result"]["detected"])
    assert (out / "handles_grid.png").stat().st_size > 1000
    assert "83.3 %" in (out / "report.md").read_text()
    # change one trial record by hand: the tables follow
    specular[0]["result"]["detected"] = not specular[0]["result"]["detected"]
    (out / "trials.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    summary2, _ = write_outputs("handles", out)
    assert summary2["detection"]["specular"]["successes"] == 1 - found
    assert summary2["confusion"]["specular_handles"]["missed"] == found
