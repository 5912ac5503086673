"""``artimap learn`` through robot_iface.cli.main."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robot_iface.cli import main
from tests.articulation._synth import DOOR, noisy


def _write(path: Path, traj: np.ndarray) -> Path:
    np.savetxt(path, traj)
    return path


def test_learn_json_on_a_real_file(shared_data: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = shared_data / "sturm_articulation" / "cabinet_one" / "001.log"
    assert main(["learn", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "revolute"
    assert set(out) == {
        "model",
        "posterior",
        "bic",
        "parameters",
        "configuration_range",
        "inlier_ratio",
        "n_poses",
    }
    assert set(out["posterior"]) == set(out["bic"]) == {"rigid", "prismatic", "revolute"}
    assert sum(out["posterior"].values()) == pytest.approx(1.0)
    params = out["parameters"]
    assert np.linalg.norm(params["axis_direction"]) == pytest.approx(1.0)
    assert 0.3 < params["radius"] < 0.45
    assert len(params["axis_point"]) == 3
    assert out["n_poses"] == 99
    lo, hi = out["configuration_range"]
    assert lo <= hi


def test_learn_prismatic_csv_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(4)
    q = np.linspace(0, 0.3, 60)
    direction = np.array([0.6, 0.8, 0.0])
    pos = q[:, None] * direction + rng.normal(0, 0.003, (60, 3))
    lines = ["t,x,y,z"] + [f"{i * 0.1},{p[0]},{p[1]},{p[2]}" for i, p in enumerate(pos)]
    path = tmp_path / "drawer.csv"
    path.write_text("\n".join(lines) + "\n")
    assert main(["learn", str(path), "--json", "--sigma-position", "0.003"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "prismatic"
    assert abs(np.dot(out["parameters"]["direction"], direction)) == pytest.approx(1, abs=1e-3)
    assert {"origin", "direction"} <= set(out["parameters"])


def test_learn_human_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(5)
    path = _write(tmp_path / "door.log", noisy(DOOR.forward_many(np.linspace(0, 1, 80)), rng))
    assert main(["learn", str(path), "--sigma-orientation", "0.035"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("model: revolute")
    assert "radius: 0.4" in out
    assert "configuration range" in out


@pytest.mark.parametrize(
    ("content", "args", "match"),
    [
        ("1 2\n", [], "3, 7 or 9 columns"),
        ("1 2 3\n", [], "at least 3 poses"),
        ("0 0 0\n1 1 1\n2 2 2\n", ["--sigma-position", "-1"], "sigma_position_m"),
    ],
)
def test_learn_bad_input_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, args: list[str], match: str
) -> None:
    path = tmp_path / "bad.log"
    path.write_text(content)
    assert main(["learn", str(path), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("artimap learn: error:")
    assert match in err
    assert err.count("\n") == 1


def test_learn_missing_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["learn", str(tmp_path / "nope.log")]) == 2
    assert "nope.log" in capsys.readouterr().err
