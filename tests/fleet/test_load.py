"""Load: ``benchmarks/load.py --quick --query-process`` (4 clients over zenoh and HTTP, 20
robots publishing state at 10 Hz, one robot running tasks, queries answered in a child
process as ``artimap serve --sim`` does): no error, every heavy query cut off by the result
limit, the robot's control loop and the state publishers never starved."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.fleet.helpers import REPO

pytestmark = [pytest.mark.net, pytest.mark.slow]


def test_quick_load_run_has_no_errors_and_no_starvation(tmp_path: Path) -> None:
    out = tmp_path / "load.json"
    proc = subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "load.py"),
            "--quick",
            "--query-process",
            "--json",
            str(out),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=400,
        check=False,
    )
    print(proc.stdout)
    assert out.exists(), proc.stderr
    res = json.loads(out.read_text())
    assert res["complete"], proc.stderr
    assert res["errors"] == 0, res["rows"]
    assert sum(r["queries"] for r in res["rows"]) == 4 * 100
    assert res["tasks_ok"] >= 1 and res["tasks_failed"] == 0
    # no starvation (generous: the machine is shared): the 100 Hz loop in the service
    # process never stopped for over 2 s, 5 times its stops with no load and 3 times the
    # stops of a loop alone in its own process; every robot kept publishing (> 2 Hz)
    bound = max(2000, 5 * res["loop_gap_idle_max_ms"], 3 * res["bystander_gap_max_ms"])
    assert res["loop_gap_max_ms"] < bound, res
    # the loop in the service's process loses no more time to long stops than a loop in a
    # process of its own (the machine's noise), give or take a generous 15 % of the run
    share, noise = res["loop_time_in_gaps_over_100ms"], res["bystander_time_in_gaps_over_100ms"]
    assert share <= noise + 0.15, res
    assert res["state_rate_min_hz"] > 2, res
    assert proc.returncode == 0, proc.stdout + proc.stderr
