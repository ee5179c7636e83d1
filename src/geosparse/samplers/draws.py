"""Random orders of indices: successive weighted draws without replacement, and uniform draws.

Every weighted sampler draws ∝ weight through :func:`.urn.successive_draws` (these functions
wrap it; the stratified cells and the Poisson-disk cover call the urn from their kernels), so the law of
docs/method.md, The sampler is written once: index i comes first with
probability w_i / Σ w, and each later position takes one of the indices not yet drawn with
probability ∝ its weight. Indices of weight 0 are never drawn.

Each draw takes one uniform ``rng.random()`` and goes down the urn's three levels of partial
sums (O(N^⅓)); the urn is filled once in O(N). K = 500 draws from a VGA map of weights read
the map once instead of drawing, dividing and partitioning a key per pixel. The uniforms come
one by one from the generator, so ``weighted_without_replacement(w, k, rng)`` is
``weighted_order(w, rng)[:k]`` for the same generator state, and a given seed gives the same
draws in every sampler that uses them.
"""

from __future__ import annotations

import numpy as np

from ..errors import NotEnoughPixelsError
from . import urn

__all__ = ["weighted_order", "weighted_without_replacement", "uniform_without_replacement"]


def _flat_weights(weights) -> np.ndarray:
    # float32 scores stay float32 (the urn sums in float64); other dtypes become float64
    weights = np.ascontiguousarray(weights).ravel()
    return weights if weights.dtype in (np.float32, np.float64) else weights.astype(np.float64)


def weighted_order(weights, rng: np.random.Generator) -> np.ndarray:
    """Every index of positive weight, in the order of successive draws ∝ weight.

    Parameters
    ----------
    weights : (N,) (or any shape, flattened) non-negative finite weights.
    rng : the generator; one ``rng.random()`` is drawn from it per index (more only in the
        rare case where rounding misses, see :mod:`.urn`).

    Returns
    -------
    (M,) int64, a permutation of ``np.flatnonzero(weights > 0)``: position 0 holds i with
    probability w_i / Σ w, and given positions 0..j−1, position j holds each remaining i with
    probability w_i / (Σ of the remaining weights). O(N + M·N^⅓).
    """
    return urn.successive_draws(_flat_weights(weights), -1, rng)


def weighted_without_replacement(weights, k: int, rng: np.random.Generator) -> np.ndarray:
    """The first ``k`` indices of :func:`weighted_order` (the same ones, for the same generator
    state), in draw order, in O(N + k·N^⅓).

    weights : (N,) non-negative finite weights, at least ``k`` of them positive.
    Raises :class:`~geosparse.errors.NotEnoughPixelsError` when fewer than k are positive.
    """
    drawn = urn.successive_draws(_flat_weights(weights), int(k), rng)
    if drawn.size < k:
        raise NotEnoughPixelsError(f"asked for {k} draws but only {drawn.size} weights are positive")
    return drawn


def uniform_without_replacement(candidates: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """``k`` distinct elements of ``candidates``, every subset (and order) equally likely."""
    return rng.choice(candidates, size=k, replace=False, shuffle=True)
