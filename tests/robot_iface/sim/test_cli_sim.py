"""``artimap sim show|list``."""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from robot_iface import _cli_sim

pytestmark = pytest.mark.sim


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="artimap")
    _cli_sim.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return int(args.handler(args))


def test_sim_show_writes_rgb_depth_and_top_view(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "k4"
    assert (
        _run(["sim", "show", "--kitchen", "kitchen4", "--out", str(out), "--renderer", "tiny"]) == 0
    )
    printed = capsys.readouterr().out.split()
    assert printed == [str(out / "rgb.png"), str(out / "depth.png"), str(out / "top.png")]
    for name in ("rgb.png", "depth.png", "top.png"):
        image = matplotlib.image.imread(out / name)
        assert image.ndim == 3 and image.shape[0] > 100
        assert np.std(image[..., :3]) > 0.02  # not blank


def test_sim_list_names_every_object(capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(["sim", "list"]) == 0
    text = capsys.readouterr().out
    assert text.count("kitchen") > 29
    assert "kitchen3/drawer_heavy: drawer, bar handle, breakaway 55.0 N" in text
