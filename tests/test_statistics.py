"""Paired statistics: a real difference is found, a null one is not (fixed seeds)."""

from __future__ import annotations

import numpy as np
import pytest

from geosparse.errors import ConfigError
from geosparse.evaluation import compare_paired, paired_bootstrap_ci, wilcoxon_p
from geosparse.evaluation.statistics import bootstrap_mean_ci


def test_known_paired_difference_is_detected():
    rng = np.random.default_rng(0)
    base = rng.uniform(0.05, 0.3, size=40)  # per-frame errors vary much more than the effect
    other = base + 0.01 + rng.normal(0, 0.005, size=40)
    c = compare_paired(other, base, seed=1)
    assert c.significant and c.ci_low > 0
    assert c.mean_difference == pytest.approx(np.mean(other - base))
    assert c.p_value < 1e-4


def test_null_difference_is_not_detected():
    rng = np.random.default_rng(5)
    base = rng.uniform(0.05, 0.3, size=40)
    other = base + rng.normal(0, 0.005, size=40)
    c = compare_paired(other, base, seed=1)
    assert not c.significant and c.ci_low < 0 < c.ci_high
    assert c.p_value > 0.05


def test_degenerate_cases():
    assert wilcoxon_p([1.0, 2.0], [1.0, 2.0]) == 1.0
    assert np.isnan(wilcoxon_p([], []))
    mean, low, high = paired_bootstrap_ci([0.2, 0.2], [0.1, 0.1])
    assert mean == pytest.approx(0.1) and low == pytest.approx(0.1) and high == pytest.approx(0.1)
    with pytest.raises(ConfigError):
        compare_paired([1.0, 2.0], [1.0])


def test_bootstrap_is_reproducible_and_brackets_the_mean():
    values = np.random.default_rng(2).normal(1.0, 0.1, size=30)
    first = bootstrap_mean_ci(values, seed=3)
    assert first == bootstrap_mean_ci(values, seed=3)
    assert first[0] < values.mean() < first[1]


def exact_signed_rank_p(diff):
    """Two-sided p of the signed-rank statistic by enumerating all 2^n sign patterns (no ties)."""
    diff = np.asarray(diff, dtype=np.float64)
    ranks = np.argsort(np.argsort(np.abs(diff))) + 1
    observed = ranks[diff > 0].sum()
    signs = (np.arange(2**diff.size)[:, None] >> np.arange(diff.size)) & 1
    w_plus = signs @ ranks
    mean = ranks.sum() / 2
    return np.mean(np.abs(w_plus - mean) >= abs(observed - mean) - 1e-9)


@pytest.mark.parametrize(
    "diff", [[0.1, 0.2, 0.3], [1.0, 2.0, 3.0, 4.0, -5.0], [0.3, -0.1, 0.25, 0.7, 0.05, -0.45, 0.6]]
)
def test_wilcoxon_p_is_the_exact_signed_rank_p(diff):
    base = np.linspace(1.0, 2.0, len(diff))
    assert wilcoxon_p(base + np.asarray(diff), base) == pytest.approx(exact_signed_rank_p(diff), rel=1e-9)
    assert wilcoxon_p(base, base + np.asarray(diff)) == pytest.approx(exact_signed_rank_p(diff), rel=1e-9)


def test_significance_follows_the_interval():
    rng = np.random.default_rng(4)
    base = rng.uniform(0.1, 0.2, size=30)
    worse = compare_paired(base + 0.02 + rng.normal(0, 0.002, 30), base, seed=0)
    better = compare_paired(base - 0.02 + rng.normal(0, 0.002, 30), base, seed=0)
    assert worse.significant and worse.ci_low > 0 and worse.n == 30
    assert better.significant and better.ci_high < 0
    assert better.mean_difference == pytest.approx(-0.02, abs=0.002)


@pytest.mark.parametrize("n", [3, 12, 40])
def test_paired_bootstrap_equals_scipy_percentile_bootstrap(n):
    """scipy.stats.bootstrap (paired, percentile) with the same generator draws the same resamples:
    the hand-written interval equals it (docs/development.md says why the project keeps its own)."""
    from scipy import stats

    rng = np.random.default_rng(n)
    a, b = rng.lognormal(-2.0, 0.6, n), rng.lognormal(-2.1, 0.6, n)
    mean, low, high = paired_bootstrap_ci(a, b, n_resamples=2000, seed=7)
    reference = stats.bootstrap(
        (a, b),
        lambda x, y, axis=-1: np.mean(x - y, axis=axis),
        paired=True,
        vectorized=True,
        n_resamples=2000,
        method="percentile",
        rng=np.random.default_rng(7),
    ).confidence_interval
    assert mean == pytest.approx(np.mean(a - b), rel=1e-12)
    np.testing.assert_allclose([low, high], [reference.low, reference.high], rtol=1e-12, atol=1e-15)
