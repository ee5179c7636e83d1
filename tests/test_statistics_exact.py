"""The bootstrap CIs and the signed-rank test against exact quantities on tiny arrays.

A bootstrap resample of n values is one of n^n equally likely draws; on four values they can
all be enumerated, and with many resamples the percentile CI is the inverse CDF of that exact
distribution at the CI's tails (the tails below are chosen away from its steps). The level of
a CI shows in its width on a large normal sample: 2·z·σ/√n.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest
from scipy import stats

from geosparse.evaluation import EvaluationConfig, compare_paired, paired_bootstrap_ci, wilcoxon_p
from geosparse.evaluation.report import build_summary
from geosparse.evaluation.statistics import (
    PairedComparison,
    bootstrap_mean_ci,
    hierarchical_bootstrap_ci,
    hierarchical_bootstrap_means,
    hierarchical_difference_ci,
)

from .test_statistics import exact_signed_rank_p
from .test_statistics_small_runs import _records, exact_distribution

VALUES = np.array([0.0, 1.0, 3.0, 7.0])


def exact_resample_means(values) -> dict[float, Fraction]:
    """Every mean of n values drawn with replacement from ``values``, with its exact probability."""
    n = len(values)
    outcomes: dict[float, Fraction] = {}
    for draw in itertools.product(values, repeat=n):
        mean = round(float(np.mean(draw)), 12)
        outcomes[mean] = outcomes.get(mean, Fraction(0)) + Fraction(1, n**n)
    return outcomes


def inverse_cdf(outcomes: dict[float, Fraction], q: float, margin: float = 0.003) -> float:
    """The smallest outcome whose exact CDF reaches ``q``; checks that q is not within
    ``margin`` of a step of the CDF (there the percentile of finitely many resamples could fall
    on either side)."""
    cdf = Fraction(0)
    for value in sorted(outcomes):
        before, cdf = cdf, cdf + outcomes[value]
        if cdf >= q:
            assert float(before) < q - margin and float(cdf) > q + margin, "q on a step of the CDF"
            return value
    raise AssertionError("q above 1")


@pytest.mark.parametrize("confidence", [0.95, 0.8, 0.6])
def test_bootstrap_ci_is_the_exact_percentile_of_the_resample_means(confidence):
    exact = exact_resample_means(VALUES)
    tail = (1 - confidence) / 2
    low, high = bootstrap_mean_ci(VALUES, confidence=confidence, n_resamples=200_000, seed=1)
    assert low == pytest.approx(inverse_cdf(exact, tail), abs=1e-12)
    assert high == pytest.approx(inverse_cdf(exact, 1 - tail), abs=1e-12)


def test_the_paired_ci_is_that_of_the_differences():
    base = np.array([0.3, 0.1, 0.7, 0.2])
    exact = exact_resample_means(VALUES)
    mean, low, high = paired_bootstrap_ci(base + VALUES, base, n_resamples=200_000, seed=2)
    assert mean == pytest.approx(VALUES.mean())
    assert low == pytest.approx(inverse_cdf(exact, 0.025), abs=1e-9)
    assert high == pytest.approx(inverse_cdf(exact, 0.975), abs=1e-9)


@pytest.mark.parametrize("confidence", [0.5, 0.9, 0.99])
def test_ci_width_on_a_large_normal_sample_gives_its_level(confidence):
    values = np.random.default_rng(0).normal(0.0, 1.0, size=1000)
    low, high = bootstrap_mean_ci(values, confidence=confidence, n_resamples=10_000, seed=0)
    z = stats.norm.ppf(0.5 + confidence / 2)
    assert high - low == pytest.approx(2 * z * values.std() / np.sqrt(values.size), rel=0.05)
    assert low < values.mean() < high


def test_bootstrap_seed_reproduces_and_changes_the_ci():
    values = np.random.default_rng(3).normal(1.0, 0.5, size=25)
    assert bootstrap_mean_ci(values, seed=4) == bootstrap_mean_ci(values, seed=4)
    assert bootstrap_mean_ci(values, seed=4) != bootstrap_mean_ci(values, seed=5)


def test_a_ci_that_touches_zero_is_not_significant():
    assert not PairedComparison(4, 0.25, 0.0, 0.5, 0.1).significant
    assert not PairedComparison(4, -0.25, -0.5, 0.0, 0.1).significant
    assert PairedComparison(4, 0.25, 1e-12, 0.5, 0.1).significant
    assert PairedComparison(4, -0.25, -0.5, -1e-12, 0.1).significant
    # three of four differences 0: a resample of only zeros has probability (3/4)^4 > 2.5 %, so
    # the CI's low end is exactly 0
    base = np.array([0.2, 0.4, 0.3, 0.5])
    for sign in (1.0, -1.0):
        c = compare_paired(base + sign * np.array([0.0, 0.0, 0.0, 0.1]), base, seed=0)
        assert (c.ci_low if sign > 0 else c.ci_high) == 0.0
        assert not c.significant


@pytest.mark.parametrize(
    "diff",
    [
        [0.0, 0.1, 0.2, 0.3, -0.05, 0.4],
        [0.0, 0.0, 0.0, 0.3, 0.2, 0.5, 0.45, -0.1, 0.6],
        [0.0, -0.2, -0.3, -0.15, -0.4, 0.05, 0.0],
    ],
)
def test_wilcoxon_drops_zero_differences(diff):
    # zero differences carry no sign: the test is that of the non-zero ones (Wilcoxon's own
    # treatment), not one that ranks the zeros (Pratt) or splits them between the signs
    base = np.linspace(1.0, 2.0, len(diff))
    diff = np.asarray(diff)
    expected = exact_signed_rank_p(diff[diff != 0])
    assert wilcoxon_p(base + diff, base) == pytest.approx(expected, rel=1e-9)


# ----------------------------------------------------------------------------- hierarchical
def exact_difference_distribution(groups_a, groups_b) -> dict[float, Fraction]:
    """Every outcome of one hierarchical resample of the paired difference A − B: frames drawn
    once for both arms, the seeds of each drawn frame independently per arm."""
    n = len(groups_a)
    outcomes: dict[float, Fraction] = {}
    for frames in itertools.product(range(n), repeat=n):
        arms = []
        for groups in (groups_a, groups_b):
            choices = [itertools.product(groups[f], repeat=len(groups[f])) for f in frames]
            weight = Fraction(1)
            for f in frames:
                weight /= len(groups[f]) ** len(groups[f])
            means = [float(np.mean([np.mean(s) for s in seeds])) for seeds in itertools.product(*choices)]
            arms.append((means, weight))
        (means_a, weight_a), (means_b, weight_b) = arms
        for ma, mb in itertools.product(means_a, means_b):
            value = round(ma - mb, 12)
            outcomes[value] = outcomes.get(value, Fraction(0)) + weight_a * weight_b / n**n
    return outcomes


GROUPS = [[1.0, 3.0], [2.0, 7.0], [4.0]]


@pytest.mark.parametrize("confidence", [0.92, 0.7])
def test_hierarchical_ci_is_the_exact_percentile(confidence):
    exact = exact_distribution(GROUPS)
    tail = (1 - confidence) / 2
    ci = hierarchical_bootstrap_ci(GROUPS, confidence=confidence, n_resamples=200_000, seed=1)
    assert ci.reason == ""
    assert ci.low == pytest.approx(inverse_cdf(exact, tail), abs=1e-9)
    assert ci.high == pytest.approx(inverse_cdf(exact, 1 - tail), abs=1e-9)


def test_hierarchical_difference_ci_is_the_exact_percentile():
    groups_a = [[1.0, 3.0], [2.0, 6.0]]
    groups_b = [[0.5], [1.0, 4.0]]
    exact = exact_difference_distribution(groups_a, groups_b)
    ci = hierarchical_difference_ci(groups_a, groups_b, confidence=0.9, n_resamples=200_000, seed=2)
    assert ci.low == pytest.approx(inverse_cdf(exact, 0.05), abs=1e-9)
    assert ci.high == pytest.approx(inverse_cdf(exact, 0.95), abs=1e-9)


def test_hierarchical_bootstrap_is_reproducible_from_its_seed():
    rng = np.random.default_rng(8)
    groups_a = [rng.uniform(0.1, 0.5, size=s) for s in (3, 1, 4, 2, 5)]
    groups_b = [rng.uniform(0.1, 0.5, size=s) for s in (2, 2, 1, 3, 4)]
    first = hierarchical_bootstrap_means(groups_a, groups_b, n_resamples=500, seed=11)
    again = hierarchical_bootstrap_means(groups_a, groups_b, n_resamples=500, seed=11)
    other = hierarchical_bootstrap_means(groups_a, groups_b, n_resamples=500, seed=12)
    for a, b, c in zip(first, again, other, strict=True):
        np.testing.assert_array_equal(a, b)
        assert not np.array_equal(a, c)
    for ci in (hierarchical_bootstrap_ci, lambda g, **kw: hierarchical_difference_ci(g, groups_b, **kw)):
        assert ci(groups_a, n_resamples=500, seed=3) == ci(groups_a, n_resamples=500, seed=3)
        assert ci(groups_a, n_resamples=500, seed=3) != ci(groups_a, n_resamples=500, seed=4)
    # the seed of a report: the default, the same on every run
    assert hierarchical_bootstrap_ci(groups_a, n_resamples=500) == hierarchical_bootstrap_ci(
        groups_a, n_resamples=500, seed=0
    )


def test_every_report_number_is_reproducible():
    config = EvaluationConfig(
        dataset="synthetic",
        ks=(100,),
        samplers=("uniform", "geometry"),
        backends=("linear",),
        seeds=(0, 1, 2),
        bootstrap_resamples=500,
    )
    frames = [f"f{f}" for f in range(5)]
    first = build_summary(_records(5, 3), config, frames)
    again = build_summary(_records(5, 3), config, frames)
    assert first.rows == again.rows and first.comparisons == again.comparisons
    numbers = [v for row in first.comparisons for v in row.values() if isinstance(v, float)]
    assert numbers and not np.isnan(numbers).all()


# ----------------------------------------------------------------------------- defaults and edge cases
def test_the_documented_defaults_are_a_95_percent_ci_of_10000_resamples_from_seed_0():
    values = np.array([0.3, 0.1, 0.7, 0.2, 0.5])
    other = np.array([0.2, 0.2, 0.4, 0.1, 0.6])
    explicit = dict(confidence=0.95, n_resamples=10000, seed=0)
    assert bootstrap_mean_ci(values) == bootstrap_mean_ci(values, **explicit)
    assert paired_bootstrap_ci(values, other) == paired_bootstrap_ci(values, other, **explicit)
    assert compare_paired(values, other) == compare_paired(values, other, **explicit)
    groups = [[v, v + 0.1] for v in values]
    others = [[v] for v in other]
    assert hierarchical_bootstrap_ci(groups) == hierarchical_bootstrap_ci(groups, **explicit)
    assert hierarchical_difference_ci(groups, others) == hierarchical_difference_ci(
        groups, others, **explicit
    )
    (default,) = hierarchical_bootstrap_means(groups)
    (explicit_draws,) = hierarchical_bootstrap_means(groups, n_resamples=10000, seed=0)
    np.testing.assert_array_equal(default, explicit_draws)


def test_empty_and_single_values():
    assert all(np.isnan(v) for v in bootstrap_mean_ci([]))
    assert bootstrap_mean_ci([0.3]) == (0.3, 0.3)
    assert all(np.isnan(v) for v in paired_bootstrap_ci([], []))
    assert paired_bootstrap_ci([0.5], [0.25]) == (0.25, 0.25, 0.25)
    empty = compare_paired([], [])
    assert empty.n == 0 and all(np.isnan(v) for v in (empty.mean_difference, empty.ci_low, empty.p_value))
    assert not empty.significant


@pytest.mark.parametrize("confidence", [0.0, 1.0, 1.5, -0.2])
def test_a_confidence_outside_0_1_is_refused(confidence):
    from geosparse.errors import ConfigError

    calls = [
        lambda: bootstrap_mean_ci([0.1, 0.2], confidence=confidence),
        lambda: compare_paired([0.1, 0.2], [0.0, 0.3], confidence=confidence),
        lambda: hierarchical_bootstrap_ci([[0.1], [0.2]], confidence=confidence, n_resamples=10),
        lambda: hierarchical_difference_ci(
            [[0.1], [0.2]], [[0.0], [0.1]], confidence=confidence, n_resamples=10
        ),
    ]
    for call in calls:
        with pytest.raises(ConfigError, match="confidence must lie in"):
            call()


def test_paired_functions_pass_on_their_level_resamples_and_seed():
    rng = np.random.default_rng(9)
    a, b = rng.normal(1.0, 0.3, 30), rng.normal(0.9, 0.3, 30)
    diff = a - b
    for call in (paired_bootstrap_ci, lambda x, y, **kw: compare_paired(x, y, **kw)):
        for options in ({"seed": 4}, {"confidence": 0.5}, {"n_resamples": 37}):
            result = call(a, b, **options)
            low, high = bootstrap_mean_ci(diff, **options)
            got = result[1:] if isinstance(result, tuple) else (result.ci_low, result.ci_high)
            assert got == (low, high), options
        assert call(a, b, seed=4) != call(a, b, seed=5)


def test_wilcoxon_of_equal_non_zero_differences():
    # all differences +1: the ranks tie, every sign pattern is equally likely; two-sided exact p
    # of the extreme pattern among 2^3 is 2/8
    assert wilcoxon_p([2.0, 3.0, 4.0], [1.0, 2.0, 3.0]) == pytest.approx(0.25)


@pytest.mark.parametrize("n, zeros", [(12, 3), (30, 6), (60, 10)])
def test_wilcoxon_with_zeros_is_the_normal_approximation_over_the_non_zero_differences(n, zeros):
    # with zero differences scipy's test uses the normal approximation; the zeros are dropped
    # before ranking (ranking them, Pratt's way, or splitting them between the signs gives
    # other p-values: 0.012 and 0.012 instead of 0.016 at n = 30)
    diff = np.r_[np.zeros(zeros), np.random.default_rng(n).normal(0.3, 1.0, n)]
    non_zero = diff[diff != 0]
    m = non_zero.size
    ranks = stats.rankdata(np.abs(non_zero))
    z = (ranks[non_zero > 0].sum() - m * (m + 1) / 4) / np.sqrt(m * (m + 1) * (2 * m + 1) / 24)
    base = np.linspace(1.0, 2.0, diff.size)
    assert wilcoxon_p(base + diff, base) == pytest.approx(2 * stats.norm.sf(abs(z)), rel=1e-6)


def test_hierarchical_means_of_no_arm_and_of_no_frame():
    assert hierarchical_bootstrap_means() == []
    (empty,) = hierarchical_bootstrap_means([], n_resamples=5)
    assert empty.shape == (5,) and np.isnan(empty).all()


def test_hierarchical_cis_pass_on_their_resamples_and_check_both_arms():
    rng = np.random.default_rng(2)
    groups_a = [rng.uniform(0, 1, 3) for _ in range(6)]
    groups_b = [rng.uniform(0, 1, 2) for _ in range(6)]
    (draws,) = hierarchical_bootstrap_means(groups_a, n_resamples=37, seed=1)
    expected = tuple(np.quantile(draws, [0.025, 0.975]))
    ci = hierarchical_bootstrap_ci(groups_a, n_resamples=37, seed=1)
    assert (ci.low, ci.high) == pytest.approx(expected, rel=1e-12)
    da, db = hierarchical_bootstrap_means(groups_a, groups_b, n_resamples=37, seed=1)
    expected = tuple(np.quantile(da - db, [0.025, 0.975]))
    ci = hierarchical_difference_ci(groups_a, groups_b, n_resamples=37, seed=1)
    assert (ci.low, ci.high) == pytest.approx(expected, rel=1e-12)
    # one frame: one seed in A but three in B is still an interval (B's seeds vary)
    ci = hierarchical_difference_ci([[0.2]], [[0.1, 0.3, 0.2]], n_resamples=50)
    assert ci.reason == "" and ci.low < ci.high
    none = hierarchical_difference_ci([[0.2]], [[0.3]])
    assert np.isnan(none.low) and np.isnan(none.high)
