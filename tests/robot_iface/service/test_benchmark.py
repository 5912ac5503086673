"""The service benchmark's quick mode runs and prints its table."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.robot_iface.service.helpers import REPO

pytestmark = [pytest.mark.net, pytest.mark.slow]


def test_service_benchmark_quick_mode_runs() -> None:
    res = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "service.py"), "--quick", "--objects", "60"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    out = res.stdout
    for case in (
        "zenoh raw echo",
        "zenoh small query",
        "http  small query",
        "zenoh large query (60 rows)",
        "http  large query (60 rows)",
    ):
        assert case in out, out
    assert "target: small query over zenoh < 1 ms median" in out
