"""The simulator benchmark runs in its quick mode, so it cannot rot."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "sim.py"


@pytest.mark.sim
@pytest.mark.slow
def test_sim_benchmark_quick_runs() -> None:
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick"],
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    for label in ("steps/s", "kitchen1", "kitchen5", "640x480", "320x240", "tiny", "ratio"):
        assert label in result.stdout
