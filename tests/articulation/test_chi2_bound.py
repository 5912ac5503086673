"""The outlier bound equals scipy's chi-square quantile (computed without scipy.stats)."""

from __future__ import annotations

import pytest
from scipy.stats import chi2

from articulation._likelihood import OUTLIER_QUANTILE, chi2_bound


@pytest.mark.parametrize("dof", [1, 2, 3, 4, 6, 7])
def test_chi2_bound_matches_scipy_stats(dof: int) -> None:
    assert chi2_bound(dof) == pytest.approx(chi2.ppf(OUTLIER_QUANTILE, dof), rel=1e-12)
