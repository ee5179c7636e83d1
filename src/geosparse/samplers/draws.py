"""Random orders of indices: successive weighted draws without replacement, and uniform draws.

Every weighted sampler draws through :func:`weighted_order` or
:func:`weighted_without_replacement`, so the law of METHOD §2 step 5 is written once: index i
comes first with probability w_i / Σ w, and each later position takes one of the indices not
yet drawn with probability ∝ its weight. Indices of weight 0 are never drawn.

The implementation is Efraimidis–Spirakis: each positive weight gets the key E_i / w_i with
E_i ~ Exp(1) independent; sorting by key gives exactly the successive-draw order (the minimum
of independent exponentials of rates w_i is the one of rate w_i with probability w_i / Σ w,
and by memorylessness the rest start afresh). The keys come from one
``rng.standard_exponential(M)`` call, M the number of positive weights, so
``weighted_without_replacement(w, k, rng)`` is ``weighted_order(w, rng)[:k]`` for the same
generator state, and a given seed gives the same draws in every sampler that uses them.
"""

from __future__ import annotations

import numpy as np

from ..errors import NotEnoughPixelsError

__all__ = ["weighted_order", "weighted_without_replacement", "uniform_without_replacement"]


def _exponential_keys(weights, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The indices of the positive ``weights`` and their keys E_i / w_i (float64)."""
    weights = np.asarray(weights).ravel()  # float32 scores stay float32; the keys are float64
    positive = np.flatnonzero(weights > 0)
    keys = rng.standard_exponential(positive.size)
    keys /= weights[positive]
    return positive, keys


def weighted_order(weights, rng: np.random.Generator) -> np.ndarray:
    """Every index of positive weight, in the order of successive draws ∝ weight.

    Parameters
    ----------
    weights : (N,) (or any shape, flattened) non-negative finite weights.
    rng : the generator; one ``standard_exponential`` call of M values is drawn from it.

    Returns
    -------
    (M,) int64, a permutation of ``np.flatnonzero(weights > 0)``: position 0 holds i with
    probability w_i / Σ w, and given positions 0..j−1, position j holds each remaining i with
    probability w_i / (Σ of the remaining weights). O(N log N).
    """
    positive, keys = _exponential_keys(weights, rng)
    # NumPy's default sort is ~5× faster than a stable one on float64; equal keys, the only
    # case where the two differ, have probability ~0 and would still be ordered the same way
    # on every run.
    return positive[np.argsort(keys)]


def weighted_without_replacement(weights, k: int, rng: np.random.Generator) -> np.ndarray:
    """The first ``k`` indices of :func:`weighted_order` (the same ones, for the same generator
    state), in draw order, in O(N).

    weights : (N,) non-negative finite weights, at least ``k`` of them positive.
    Raises :class:`~geosparse.errors.NotEnoughPixelsError` when fewer than k are positive.
    """
    positive, keys = _exponential_keys(weights, rng)
    if k > positive.size:
        raise NotEnoughPixelsError(f"asked for {k} draws but only {positive.size} weights are positive")
    chosen = np.argpartition(keys, k - 1)[:k] if k < positive.size else np.arange(positive.size)
    return positive[chosen[np.argsort(keys[chosen], kind="stable")]]


def uniform_without_replacement(candidates: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """``k`` distinct elements of ``candidates``, every subset (and order) equally likely."""
    return rng.choice(candidates, size=k, replace=False, shuffle=True)
