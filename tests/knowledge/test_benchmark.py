"""The knowledge-base benchmark script runs (tiny size), so it cannot rot."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "kb.py"


@pytest.mark.slow
def test_kb_benchmark_runs() -> None:
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--objects", "20", "--limit-s", "10"],
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    for label in (
        "load (typed put, validated)",
        "handles_not_cleaned_since",
        "nearest_object",
        "handle_of",
        "rdflib/embedded",
        "target",
    ):
        assert label in result.stdout
