"""A part that moved since the map saw it: the handle click tells where it is now."""

from __future__ import annotations

import pytest

from robot_iface.eval._teach import run_teach_repeat


def test_a_spring_loaded_drawer_that_shut_itself_is_closed_and_opened_from_where_it_is() -> None:
    # kitchen2's top drawer has a closing spring: released after the teach, it shuts
    # itself, while the map's last episode says it was left 0.38 m open
    out = run_teach_repeat("kitchen2", "drawer_top", "drawer", distance_m=1.1, side_m=0.0, seed=0)
    assert out["taught"], out
    assert out["teach_opening"] > 0.35
    assert out["teach_final_opening"] < 0.01  # the spring shut it
    close, open_ = out["repetitions"]
    # the click on the handle of the shut drawer is on its path: start from there
    assert close["recalled"] and close["q_seen"] == pytest.approx(0.0, abs=0.03), close
    assert close["success"], close
    assert open_["recalled"] and open_["success"], open_
    assert open_["opening"] > 0.35
