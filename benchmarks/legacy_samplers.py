"""The samplers as they were before the weighted urn, kept outside the package as the peers of
the benchmarks and of the quality comparison (``benchmarks/sampler_quality.py``).

- :func:`weighted_order` / :func:`weighted_without_replacement`: Efraimidis–Spirakis keys
  E_i / w_i for every positive weight, then a full sort / a partition of the k smallest.
- ``stratified-old``: one global weighted order, then a sort by (cell, rank) to take the first
  ``quota`` of every cell. Same law as ``stratified`` (the random stream differs).
- ``poisson-disk-old``: dart throwing over one full weighted visiting order, with the largest
  radius (bisection to 1 %, every trial a full pass) at which K pixels are accepted.

Importing this module registers the two samplers, with the options of the new ones.
"""

from __future__ import annotations

import math
from typing import Literal, Unpack

import numba
import numpy as np

from geosparse.errors import ConfigError, NotEnoughPixelsError
from geosparse.geometry import ReliabilityOptions
from geosparse.samplers import register_sampler
from geosparse.samplers.spatial import (
    MinDistance,
    Weight,
    allocate_quotas,
    cell_of,
    pixel_weights,
    stratified_grid,
)

__all__ = ["weighted_order", "weighted_without_replacement", "stratified_indices", "poisson_disk_indices"]

#: Relative precision of the bisection on the Poisson-disk radius.
RADIUS_TOLERANCE = 0.01


def _exponential_keys(weights, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    weights = np.asarray(weights).ravel()
    positive = np.flatnonzero(weights > 0)
    keys = rng.standard_exponential(positive.size)
    keys /= weights[positive]
    return positive, keys


def weighted_order(weights, rng: np.random.Generator) -> np.ndarray:
    """Every index of positive weight in the order of successive draws ∝ weight (full sort)."""
    positive, keys = _exponential_keys(weights, rng)
    return positive[np.argsort(keys)]


def weighted_without_replacement(weights, k: int, rng: np.random.Generator) -> np.ndarray:
    """The first ``k`` successive draws ∝ weight (a key per weight and a partition)."""
    positive, keys = _exponential_keys(weights, rng)
    if k > positive.size:
        raise NotEnoughPixelsError(f"asked for {k} draws but only {positive.size} weights are positive")
    chosen = np.argpartition(keys, k - 1)[:k] if k < positive.size else np.arange(positive.size)
    return positive[chosen[np.argsort(keys[chosen], kind="stable")]]


def _weighted_visit(weights: np.ndarray, candidates: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return weighted_order(np.asarray(weights).ravel()[candidates], rng)


def _candidates(request, weights: np.ndarray | None) -> tuple[np.ndarray, str]:
    if weights is None:
        return np.flatnonzero(request.valid), "valid pixels"
    return np.flatnonzero(weights.ravel() > 0), "pixels with a positive reliability"


def stratified_indices(shape, candidates, k, rng, weights=None, pick="random") -> np.ndarray:
    """``k`` distinct flat indices from ``candidates`` spread over the stratified grid."""
    if k == 0:
        return np.empty(0, dtype=np.int64)
    row_edges, col_edges = stratified_grid(shape, k)
    n_cells = (row_edges.size - 1) * (col_edges.size - 1)
    cell = cell_of(*np.divmod(candidates, shape[1]), row_edges, col_edges)
    quota = allocate_quotas(np.bincount(cell, minlength=n_cells), k, rng)
    n = candidates.size
    if weights is None:
        by_key = rng.permutation(n)
    elif pick == "max":
        w = np.asarray(weights, dtype=np.float64).ravel()[candidates]
        shuffled = rng.permutation(n)
        by_key = shuffled[np.argsort(-w[shuffled], kind="stable")]
    else:
        by_key = _weighted_visit(weights, candidates, rng)
    rank = np.empty(n, dtype=np.int64)
    rank[by_key] = np.arange(n)
    order = np.argsort(cell * n + rank)
    sorted_cell = cell[order]
    first = np.searchsorted(sorted_cell, np.arange(n_cells))
    rank_in_cell = np.arange(n) - first[sorted_cell]
    chosen = order[rank_in_cell < quota[sorted_cell]]
    return candidates[rng.permutation(chosen)]


@register_sampler("stratified-old")
def _stratified(
    request,
    rng,
    *,
    weight: Weight = "uniform",
    pick: Literal["random", "max"] = "random",
    **geometry_options: Unpack[ReliabilityOptions],
):
    if pick == "max" and weight != "geometry":
        raise ConfigError("pick=max needs weight=geometry")
    weights = pixel_weights(request, weight, geometry_options)
    candidates, what = _candidates(request, weights)
    k = request.checked_k(candidates.size, what)
    return stratified_indices(request.depth.shape, candidates, k, rng, weights, pick), weights


@numba.njit(cache=True)
def _dart_throwing(rows, cols, height, width, radius, k):
    """Indices into (rows, cols), in visiting order, of the first ≤ k points that are at
    least ``radius`` from every earlier accepted point (background grid of side radius/√2)."""
    side = radius / math.sqrt(2.0)
    grid_h = int(height / side) + 1
    grid_w = int(width / side) + 1
    grid = np.full((grid_h, grid_w), -1, dtype=np.int64)
    accepted = np.empty(k, dtype=np.int64)
    r2 = radius * radius
    count = 0
    for i in range(rows.size):
        y = rows[i]
        x = cols[i]
        gy = int(y / side)
        gx = int(x / side)
        if grid[gy, gx] >= 0:
            continue
        ok = True
        for ny in range(max(gy - 2, 0), min(gy + 3, grid_h)):
            for nx in range(max(gx - 2, 0), min(gx + 3, grid_w)):
                j = grid[ny, nx]
                if j >= 0:
                    dy = y - rows[j]
                    dx = x - cols[j]
                    if dy * dy + dx * dx < r2:
                        ok = False
                        break
            if not ok:
                break
        if ok:
            grid[gy, gx] = i
            accepted[count] = i
            count += 1
            if count == k:
                break
    return accepted[:count]


def poisson_disk_indices(
    shape, candidates, k, rng, weights=None, min_distance=None
) -> tuple[np.ndarray, float]:
    """Dart throwing over one visiting order, at the largest radius (bisection) giving k."""
    if k == 0:
        return np.empty(0, dtype=np.int64), math.inf
    order = rng.permutation(candidates.size) if weights is None else _weighted_visit(weights, candidates, rng)
    visit = candidates[order]
    rows, cols = (np.ascontiguousarray(a, dtype=np.float64) for a in np.divmod(visit, shape[1]))
    h, w_ = shape

    def throw(radius: float) -> np.ndarray:
        return visit[_dart_throwing(rows, cols, h, w_, radius, k)]

    if min_distance is not None:
        return throw(min_distance), min_distance
    diagonal = math.hypot(h, w_)
    if k == 1:
        return visit[:1], diagonal
    low, best = 1.0, visit[:k]
    high = min(diagonal, 2.0 * math.sqrt(candidates.size / k) + 2.0)
    found = throw(high)
    while found.size == k and high < diagonal:
        low, best, high = high, found, min(diagonal, 2.0 * high)
        found = throw(high)
    while high - low > RADIUS_TOLERANCE * low:
        middle = 0.5 * (low + high)
        found = throw(middle)
        if found.size == k:
            low, best = middle, found
        else:
            high = middle
    return best, low


@register_sampler("poisson-disk-old")
def _poisson_disk(
    request,
    rng,
    *,
    weight: Weight = "uniform",
    min_distance: MinDistance | None = None,
    **geometry_options: Unpack[ReliabilityOptions],
):
    weights = pixel_weights(request, weight, geometry_options)
    candidates, what = _candidates(request, weights)
    k = request.checked_k(candidates.size, what)
    flat, radius = poisson_disk_indices(request.depth.shape, candidates, k, rng, weights, min_distance)
    if flat.size < k and not request.allow_fewer:
        raise NotEnoughPixelsError(f"only {flat.size} of k={k} pixels fit at min_distance={radius:g} px")
    return flat, weights
