"""agents.metrics.welch_interval against SciPy's Welch test."""
import numpy as np
import pytest
from scipy.stats import ttest_ind

from agents.metrics import welch_interval


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_scipy_welch_confidence_interval(seed):
    r = np.random.default_rng(seed)
    a, b = r.normal(1.0, 1.0, 30), r.lognormal(0.0, 1.0, 17)
    d, hw = welch_interval(a, b)
    ci = ttest_ind(a, b, equal_var=False).confidence_interval()
    assert d == pytest.approx(a.mean() - b.mean())
    assert (d - hw, d + hw) == pytest.approx((ci.low, ci.high), rel=1e-9)


def test_degenerate_inputs():
    assert all(np.isnan(welch_interval([1.0], [1.0, 2.0])))
    assert welch_interval([2.0, 2.0], [1.0, 1.0]) == (1.0, 0.0)
