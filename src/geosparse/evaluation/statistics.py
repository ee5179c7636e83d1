"""Paired comparisons of two samplers over the same frames, and confidence intervals of means.

The paired functions take the per-frame metric of sampler A and of sampler B on the same
frames, in the same order, and look at the paired difference d = A − B (negative: A has less
error).

The hierarchical bootstrap (:func:`hierarchical_bootstrap_ci`, :func:`hierarchical_difference_ci`)
takes the values of every seed of every frame: a resample draws the frames with replacement,
then the seeds of each drawn frame with replacement, and averages seeds within a frame, then
frames. Both sources of variation enter the CI: with one frame it is the seed-to-seed spread,
with one seed per frame the frame-to-frame spread. Where neither varies (one frame, one seed)
there is no interval, and the functions say why instead of returning a zero-width one.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from ..errors import ConfigError

__all__ = [
    "PairedComparison",
    "paired_bootstrap_ci",
    "wilcoxon_p",
    "compare_paired",
    "bootstrap_mean_ci",
    "Interval",
    "hierarchical_bootstrap_means",
    "hierarchical_bootstrap_ci",
    "hierarchical_difference_ci",
    "ci_unavailable_reason",
    "signed_rank_unavailable_reason",
]

#: Values drawn per chunk of resamples (frames × seeds × resamples), to bound the memory.
_CHUNK_VALUES = 2_000_000


@dataclass(frozen=True)
class PairedComparison:
    """Mean paired difference A − B with its bootstrap CI and the Wilcoxon signed-rank p-value."""

    n: int
    mean_difference: float
    ci_low: float
    ci_high: float
    p_value: float

    @property
    def significant(self) -> bool:
        """The CI excludes 0 (at the CI's confidence level)."""
        return self.ci_low > 0 or self.ci_high < 0


def _paired(a, b) -> np.ndarray:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ConfigError(f"paired values must be two 1-D arrays of one length, got {a.shape} and {b.shape}")
    return a - b


def bootstrap_mean_ci(
    values, *, confidence: float = 0.95, n_resamples: int = 10000, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean of ``values`` (1-D); (nan, nan) when empty."""
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        return float("nan"), float("nan")
    if not 0 < confidence < 1:
        raise ConfigError(f"confidence must lie in (0, 1), got {confidence}")
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, values.size, size=(n_resamples, values.size))
    means = values[picks].mean(axis=1)
    tail = (1 - confidence) / 2
    low, high = np.quantile(means, [tail, 1 - tail])
    return float(low), float(high)


def paired_bootstrap_ci(
    a: ArrayLike, b: ArrayLike, *, confidence: float = 0.95, n_resamples: int = 10000, seed: int = 0
) -> tuple[float, float, float]:
    """Mean of A − B and its percentile bootstrap CI (frames resampled with replacement).

    Examples
    --------
    >>> from geosparse.evaluation import paired_bootstrap_ci
    >>> paired_bootstrap_ci([1.0, 2.0, 3.0, 4.0], [0.5, 1.5, 2.5, 3.5], n_resamples=1000)
    (0.5, 0.5, 0.5)
    """
    diff = _paired(a, b)
    low, high = bootstrap_mean_ci(diff, confidence=confidence, n_resamples=n_resamples, seed=seed)
    return float(diff.mean()) if diff.size else float("nan"), low, high


def wilcoxon_p(a: ArrayLike, b: ArrayLike) -> float:
    """Two-sided Wilcoxon signed-rank p-value of A − B; 1.0 when all differences are 0.

    NaN with fewer than one pair. With few pairs the test cannot reach small p-values (with 3
    frames the smallest two-sided exact p is 0.25).
    """
    diff = _paired(a, b)
    if diff.size == 0:
        return float("nan")
    if np.all(diff == 0):
        return 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy warns about small samples; the docstring says so
        return float(stats.wilcoxon(diff, zero_method="wilcox", alternative="two-sided").pvalue)


def compare_paired(
    a: ArrayLike, b: ArrayLike, *, confidence: float = 0.95, n_resamples: int = 10000, seed: int = 0
) -> PairedComparison:
    """Bootstrap CI and Wilcoxon test of the paired difference A − B.

    Examples
    --------
    >>> from geosparse.evaluation import compare_paired
    >>> c = compare_paired([1.0, 2.0, 3.0, 4.0], [0.5, 1.0, 2.5, 3.5], n_resamples=1000)
    >>> c.n, c.mean_difference, c.ci_low <= c.mean_difference <= c.ci_high, c.p_value
    (4, 0.625, True, 0.125)
    """
    mean, low, high = paired_bootstrap_ci(a, b, confidence=confidence, n_resamples=n_resamples, seed=seed)
    return PairedComparison(int(np.size(a)), mean, low, high, wilcoxon_p(a, b))


# ----------------------------------------------------------------------------- hierarchical
@dataclass(frozen=True)
class Interval:
    """A confidence interval ``[low, high]``, or NaNs and the ``reason`` there is none."""

    low: float
    high: float
    reason: str = ""


def _groups(groups) -> list[np.ndarray]:
    arrays = [np.asarray(g, dtype=np.float64).ravel() for g in groups]
    if any(a.size == 0 for a in arrays):
        raise ConfigError("every frame needs at least one value (seed) for the bootstrap")
    return arrays


def ci_unavailable_reason(*arms) -> str:
    """Why no hierarchical bootstrap CI can be formed, or "" if one can.

    Each arm is a list with one array of seed values per frame (the arms of a paired difference
    cover the same frames). There is none without frames, nor with one frame that has one seed
    in every arm: nothing would vary.
    """
    arms = [_groups(arm) for arm in arms]
    if not arms or not arms[0]:
        return "no successful frame"
    if len(arms[0]) == 1 and all(arm[0].size == 1 for arm in arms):
        return "one frame, one seed: nothing to resample"
    return ""


def signed_rank_unavailable_reason(n_frames: int) -> str:
    """Why no signed-rank test over ``n_frames`` paired frames can be made, or ""."""
    if n_frames == 0:
        return "no frame where both succeeded"
    if n_frames == 1:
        return "one frame: a test needs several"
    return ""


def hierarchical_bootstrap_means(*arms, n_resamples: int = 10000, seed: int = 0) -> list[np.ndarray]:
    """Per arm, the (n_resamples,) means of hierarchical resamples.

    An arm is a list with one array of seed values per frame (sizes may differ); all arms cover
    the same frames. A resample draws the frames with replacement, once for every arm (the
    pairing), then for each drawn frame its seeds with replacement, independently per arm (the
    draws of two samplers share nothing but the frame); seeds are averaged within a frame,
    then frames.
    """
    arms = [_groups(arm) for arm in arms]
    n_frames = len(arms[0]) if arms else 0
    if any(len(arm) != n_frames for arm in arms):
        raise ConfigError(f"the arms must cover the same frames, got {[len(a) for a in arms]}")
    if n_frames == 0:
        return [np.full(n_resamples, np.nan) for _ in arms]
    rng = np.random.default_rng(seed)
    tables = [_padded(arm) for arm in arms]
    width = max(t[0].shape[1] for t in tables)
    chunk = max(1, _CHUNK_VALUES // (n_frames * width * len(arms)))
    means = [np.empty(n_resamples) for _ in arms]
    for start in range(0, n_resamples, chunk):
        count = min(chunk, n_resamples - start)
        frames = rng.integers(0, n_frames, size=(count, n_frames))
        for (table, sizes), out in zip(tables, means, strict=True):
            n_seeds = sizes[frames]  # (count, F): seeds of each drawn frame
            picks = (rng.random((count, n_frames, table.shape[1])) * n_seeds[..., None]).astype(np.int64)
            used = np.arange(table.shape[1]) < n_seeds[..., None]  # a frame's first n_seeds draws
            values = np.where(used, table[frames[..., None], picks], 0.0)
            out[start : start + count] = (values.sum(axis=2) / n_seeds).mean(axis=1)
    return means


def _padded(groups: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    sizes = np.array([g.size for g in groups])
    table = np.zeros((len(groups), int(sizes.max())))
    for row, g in enumerate(groups):
        table[row, : g.size] = g
    return table, sizes


def _percentiles(draws: np.ndarray, confidence: float) -> tuple[float, float]:
    if not 0 < confidence < 1:
        raise ConfigError(f"confidence must lie in (0, 1), got {confidence}")
    tail = (1 - confidence) / 2
    low, high = np.quantile(draws, [tail, 1 - tail])
    return float(low), float(high)


def hierarchical_bootstrap_ci(
    groups, *, confidence: float = 0.95, n_resamples: int = 10000, seed: int = 0
) -> Interval:
    """Percentile CI of the mean over frames of the per-frame seed means.

    ``groups``: one array of seed values per frame. See the module doc.
    """
    reason = ci_unavailable_reason(groups)
    if reason:
        return Interval(math.nan, math.nan, reason)
    (draws,) = hierarchical_bootstrap_means(groups, n_resamples=n_resamples, seed=seed)
    return Interval(*_percentiles(draws, confidence))


def hierarchical_difference_ci(
    groups_a, groups_b, *, confidence: float = 0.95, n_resamples: int = 10000, seed: int = 0
) -> Interval:
    """Percentile CI of the mean paired difference A − B over frames (hierarchical bootstrap).

    ``groups_a[i]`` and ``groups_b[i]`` are the seed values of frame i under A and under B.
    """
    reason = ci_unavailable_reason(groups_a, groups_b)
    if reason:
        return Interval(math.nan, math.nan, reason)
    draws_a, draws_b = hierarchical_bootstrap_means(groups_a, groups_b, n_resamples=n_resamples, seed=seed)
    return Interval(*_percentiles(draws_a - draws_b, confidence))
