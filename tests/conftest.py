"""Shared fixtures: seeded randomness only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
#: Real recorded data shipped beside the repository (see each folder's README).
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture
def rng() -> np.random.Generator:
    """The one seeded generator for tests; pass it explicitly."""
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``; the tests that use it fail loudly when it is absent."""
    if not SHARED_DATA.is_dir():
        raise FileNotFoundError(f"shared data folder not found at {SHARED_DATA}")
    return SHARED_DATA
