"""Tukey HSD critical difference: table values, the fast quantile against scipy, tukey_hsd."""
import numpy as np
import pytest
from scipy import stats

from flocking_core.optimize.tukey import critical_difference, ms_within, studentized_range_quantile


@pytest.mark.parametrize("k, df, q", [(3, 12, 3.773), (5, 20, 4.232), (2, 10, 3.151), (4, 30, 3.845), (10, 60, 4.646)])
def test_studentized_range_table_values(k, df, q):
    # classical tables of q_0.05(k, df) (e.g. Harter 1960), three decimals
    assert studentized_range_quantile(k, df, 0.05) == pytest.approx(q, abs=6e-4)
    assert studentized_range_quantile(k, df, 0.05, "scipy") == pytest.approx(q, abs=6e-4)


@pytest.mark.parametrize("k, df, alpha", [(2, 2, 0.05), (3, 20, 0.05), (7, 70, 0.05), (7, 413, 0.05),
                                          (10, 590, 0.01), (6, 33, 0.2), (16, 5, 0.05)])
def test_fast_quantile_matches_scipy(k, df, alpha):
    fast = studentized_range_quantile(k, df, alpha, "fast")
    exact = stats.studentized_range.ppf(1 - alpha, k, df)
    assert fast == pytest.approx(exact, rel=1e-6)


def test_critical_difference_formula_and_inputs():
    rng = np.random.default_rng(0)
    data = rng.normal(size=(4, 9))
    mse = ms_within(data)
    pooled = np.mean(data.var(axis=1, ddof=1))  # balanced: MSE = mean of the group variances
    assert mse == pytest.approx(pooled)
    d = critical_difference(data, 0.05)
    assert d == pytest.approx(studentized_range_quantile(4, 32, 0.05) * np.sqrt(mse / 9))
    assert critical_difference([list(r) for r in data], 0.05) == pytest.approx(d)
    assert critical_difference(np.ones((3, 5)), 0.05) == 0.0
    with pytest.raises(ValueError):
        critical_difference([[1, 2, 3], [1, 2]], 0.05)
    with pytest.raises(ValueError):
        critical_difference([[1, 2, 3]], 0.05)


def test_conclusions_agree_with_scipy_tukey_hsd():
    rng = np.random.default_rng(3)
    groups = [rng.normal(loc, 1.0, size=12) for loc in (0.0, 0.3, 1.4, 1.6, 3.0)]
    d = critical_difference(groups, 0.05)
    means = [g.mean() for g in groups]
    res = stats.tukey_hsd(*groups)
    for i in range(5):
        for j in range(i + 1, 5):
            ours = abs(means[i] - means[j]) >= d
            assert ours == (res.pvalue[i, j] < 0.05), (i, j, means[i] - means[j], d, res.pvalue[i, j])


def test_the_shipped_table_holds_the_fast_method():
    from flocking_core.optimize import tukey

    table = tukey.quantile_lookup()
    assert len(table) == len(tukey.TABLE_ALPHAS) * len(tukey.TABLE_GROUPS) * len(tukey.TABLE_SAMPLES)
    for (k, df, alpha), q in sorted(table.items())[::3]:  # a third of the entries, every k (~2 s)
        assert q == pytest.approx(tukey.fast_quantile(k, df, alpha), rel=1e-12), (k, df, alpha)
    assert studentized_range_quantile(7, 70, 0.05) == table[(7, 70, 0.05)]
    assert (7, 71, 0.05) not in table and studentized_range_quantile(7, 71, 0.05) > 0.0  # computed on a miss
