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


def test_seed_table_says_whether_each_anchor_holds_on_the_other_seeds():
    from agents.benchmark import seed_table

    r = np.random.default_rng(3)
    suite_zero, suite_ref = r.normal(20.0, 2.0, 32), r.normal(1.0, 0.05, 32)
    other_zero, other_ref = r.normal(20.0, 2.0, 32), r.normal(2.0, 0.05, 32)  # the reference's J doubled

    def run(costs):
        return {"tasks": {"t": {"episodes": [{"cost": float(c)} for c in costs], "score": 50.0}}}

    other = {"tasks": {"t": {"status": "scored", "score": 40.0,
                             "anchors": {"cost_zero": float(other_zero.mean()), "cost_reference": float(other_ref.mean())},
                             "anchor_costs": {"cost_zero": list(other_zero), "cost_reference": list(other_ref)}}}}
    row = seed_table(run([0.0]), other, run(suite_zero), run(suite_ref)).splitlines()[2]
    zero_cell, ref_cell = row.split(" | ")[3], row.split(" | ")[6]
    assert zero_cell.endswith("(holds)") and ref_cell.endswith("(differs)") and ref_cell.startswith("+10")  # about +100 %
    del other["tasks"]["t"]["anchor_costs"]  # a run recorded without the anchors' episodes
    assert " | n/a | " in seed_table(run([0.0]), other, run(suite_zero), run(suite_ref)).splitlines()[2]
