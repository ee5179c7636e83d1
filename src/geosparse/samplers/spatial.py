"""Samplers that spread the K pixels over the image.

- ``stratified``: the image is cut into ≈ K cells of (nearly) equal area on an aspect-aware
  grid; every cell with drawable pixels gets ⌊K/C⌋ or ⌈K/C⌉ samples (C such cells, the
  extra ones to cells chosen uniformly at random), a cell with fewer drawable pixels than
  its share hands the rest to the other cells, again uniformly at random, so empty cells
  bias nothing. Inside a cell the pixels are drawn uniformly (default), ∝ reliability
  (``weight=geometry``), or the most reliable are taken (``weight=geometry,pick=max``).
  When K ≤ C every cell receives at most one sample.
- ``poisson-disk``: blue noise (Xiong et al. 2020). Candidates are visited in a random order
  (uniform, or ∝ reliability with ``weight=geometry``: the order of successive weighted draws
  without replacement) and a pixel is accepted when no accepted pixel lies closer than r
  (dart throwing). The largest r (bisection, 1 % relative) for which K pixels get accepted
  is used, so the result has exactly K pixels, **every pair at least r pixels apart**, and
  ``r ≥ max(1, (√(N/(πK)) − 0.71)/1.01)`` with N the drawable pixels (a maximal set of
  radius r covers every candidate with disks of at most π(r + 1/√2)² pixels, so dart
  throwing reaches K whenever that is ≤ N/K). ``min_distance=r`` fixes r instead.

With ``weight=geometry`` both take the options of
:data:`~geosparse.reliability.ReliabilityOptions` (β, neighbourhood, optional terms).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Unpack

import numba
import numpy as np

from ..errors import ConfigError, NotEnoughPixelsError, Remedy
from ..options import Range, check_value
from ..reliability import ReliabilityOptions
from .draws import weighted_order
from .paper import geometry_weights
from .registry import SampleRequest, register_sampler

__all__ = [
    "stratified_grid",
    "allocate_quotas",
    "stratified_indices",
    "poisson_disk_indices",
    "poisson_disk_radius_bound",
    "RECOMMENDED_SAMPLER",
]

#: The sampler the command line uses unless told otherwise: in the sampler study
#: (scripts/sampler_study.py, docs/study/report.md) reliability-weighted Poisson-disk sampling had
#: the lowest completion MAE of all samplers, 8–31% below uniform at every K, in every setting
#: (synthetic true depth, simulated Kinect, real Kinect frames; linear and colorization backends),
#: while the paper's ``geometry`` sampler (β = 2) was 4–49% above uniform. ``sample()`` itself keeps ``geometry``,
#: the paper's method, as its default.
RECOMMENDED_SAMPLER = "poisson-disk:weight=geometry"

#: Relative precision of the bisection on the Poisson-disk radius.
RADIUS_TOLERANCE = 0.01

#: A fixed Poisson-disk radius, in pixels.
MinDistance = Annotated[float, Range(1)]
#: How pixels are weighted: all alike, or by their reliability.
Weight = Literal["uniform", "geometry"]


# ----------------------------------------------------------------------------- shared
def pixel_weights(request: SampleRequest, weight: Weight, geometry_options: ReliabilityOptions) -> np.ndarray | None:
    """(H, W) float32 reliability for ``weight="geometry"``, None for ``"uniform"``."""
    if weight == "geometry":
        return geometry_weights(request, **geometry_options)
    if geometry_options:
        raise ConfigError(
            f"options {sorted(geometry_options)} only apply with weight=geometry; "
            "add weight=geometry or drop them"
        )
    return None


def _weighted_visit(weights: np.ndarray, candidates: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Positions 0..N−1 of ``candidates`` in the order of successive draws ∝ their weight."""
    order = weighted_order(np.asarray(weights).ravel()[candidates], rng)
    if order.size != candidates.size:
        raise ConfigError("weighted candidates must all have a positive weight")
    return order


def _candidates(request: SampleRequest, weights: np.ndarray | None) -> tuple[np.ndarray, str]:
    if weights is None:
        return np.flatnonzero(request.valid), "valid pixels"
    return np.flatnonzero(weights.ravel() > 0), "pixels with a positive reliability"


# ----------------------------------------------------------------------------- stratified
def stratified_grid(shape: tuple[int, int], k: int) -> tuple[np.ndarray, np.ndarray]:
    """Cell edges of the grid of ≈ ``k`` nearly square, nearly equal cells over ``shape``.

    Returns ``(row_edges, col_edges)``, int64 arrays of length n_rows + 1 and n_cols + 1
    from 0 to H and W: cell (i, j) is rows ``row_edges[i]:row_edges[i+1]`` and columns
    ``col_edges[j]:col_edges[j+1]``. n_rows · n_cols ≥ k unless the image has fewer pixels;
    among row counts near √(k·H/W) (and column counts near √(k·W/H)) the grid with the
    least ``cells/k − 1 + |log(cell height / cell width)|`` is used (few extra cells, square
    cells).
    """
    h, w = shape
    ideal_rows, ideal_cols = math.sqrt(k * h / w), math.sqrt(k * w / h)
    options = {math.floor(ideal_rows), math.ceil(ideal_rows)}
    options |= {math.ceil(k / max(1, c)) for c in (math.floor(ideal_cols), math.ceil(ideal_cols))}

    def cost(n_rows: int) -> tuple[float, int, int]:
        n_rows = max(1, min(h, k, n_rows))
        n_cols = max(1, min(w, math.ceil(k / n_rows)))
        excess = n_rows * n_cols / k - 1
        return excess + abs(math.log((h / n_rows) / (w / n_cols))), n_rows, n_cols

    _, n_rows, n_cols = min(cost(n) for n in options)
    row_edges = np.round(np.linspace(0, h, n_rows + 1)).astype(np.int64)
    col_edges = np.round(np.linspace(0, w, n_cols + 1)).astype(np.int64)
    return row_edges, col_edges


def cell_of(rows: np.ndarray, cols: np.ndarray, row_edges: np.ndarray, col_edges: np.ndarray) -> np.ndarray:
    """int64 cell number (row-major) of each pixel (rows, cols) in the grid of the edges."""
    row_cell = np.repeat(np.arange(row_edges.size - 1), np.diff(row_edges))
    col_cell = np.repeat(np.arange(col_edges.size - 1), np.diff(col_edges))
    return row_cell[rows] * (col_edges.size - 1) + col_cell[cols]


def allocate_quotas(capacity: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """How many of ``k`` samples each cell gets, never more than its ``capacity``.

    Every round splits what is left equally over the cells that still have room, the
    remainder going to cells chosen uniformly at random; a cell that cannot take its share
    returns the excess to the next round. ``capacity`` : (C,) int drawable pixels per cell,
    summing to ≥ k. Returns (C,) int64 summing to k.
    """
    capacity = np.asarray(capacity, dtype=np.int64)
    if capacity.sum() < k:
        raise NotEnoughPixelsError(f"{k} samples do not fit into cells holding {int(capacity.sum())} pixels")
    quota = np.zeros_like(capacity)
    left = int(k)
    while left > 0:
        open_cells = np.flatnonzero(quota < capacity)
        share, extra = divmod(left, open_cells.size)
        add = np.full(open_cells.size, share, dtype=np.int64)
        add[rng.choice(open_cells.size, size=extra, replace=False)] += 1
        add = np.minimum(add, capacity[open_cells] - quota[open_cells])
        quota[open_cells] += add
        left -= int(add.sum())
    return quota


def stratified_indices(
    shape: tuple[int, int],
    candidates: np.ndarray,
    k: int,
    rng: np.random.Generator,
    weights: np.ndarray | None = None,
    pick: str = "random",
) -> np.ndarray:
    """``k`` distinct flat indices from ``candidates``, spread over :func:`stratified_grid`.

    Parameters
    ----------
    shape : (H, W) of the image.
    candidates : (N,) int64 flat indices of the drawable pixels (positive weight if weighted).
    weights : (H, W) reliability, or None for uniform picks inside each cell.
    pick : ``"random"`` (uniform, or successive draws ∝ weight inside a cell) or ``"max"``
        (the highest weights of the cell, ties broken at random; needs ``weights``).

    Returns (k,) int64 in random order.
    """
    if pick not in ("random", "max"):
        raise ConfigError(f"pick must be 'random' or 'max', got {pick!r}")
    if pick == "max" and weights is None:
        raise ConfigError("pick=max takes the most reliable pixel of a cell; it needs weight=geometry")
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
    # Sorting by (cell, rank of key) in one integer sort is several times faster than lexsort.
    rank = np.empty(n, dtype=np.int64)
    rank[by_key] = np.arange(n)
    order = np.argsort(cell * n + rank)
    sorted_cell = cell[order]
    first = np.searchsorted(sorted_cell, np.arange(n_cells))
    rank_in_cell = np.arange(n) - first[sorted_cell]
    chosen = order[rank_in_cell < quota[sorted_cell]]
    return candidates[rng.permutation(chosen)]


@register_sampler("stratified")
def _stratified(request: SampleRequest, rng: np.random.Generator, *, weight: Weight = "uniform",
                pick: Literal["random", "max"] = "random", **geometry_options: Unpack[ReliabilityOptions]):
    """K pixels spread over ≈ K equal cells; ``weight=geometry``, ``pick=max`` choose inside cells."""
    weights = pixel_weights(request, weight, geometry_options)
    candidates, what = _candidates(request, weights)
    k = request.checked_k(candidates.size, what)
    return stratified_indices(request.depth.shape, candidates, k, rng, weights, pick), weights


# ----------------------------------------------------------------------------- Poisson disk
@numba.njit(cache=True)
def _dart_throwing(rows, cols, height, width, radius, k):
    """Indices into (rows, cols), in visiting order, of the first ≤ k points that are at
    least ``radius`` from every earlier accepted point. A background grid of cells of side
    radius/√2 holds at most one accepted point each; neighbours closer than radius lie
    within two cells."""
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


def poisson_disk_radius_bound(n_candidates: int, k: int) -> float:
    """The least radius (pixels) the Poisson-disk sampler reaches for K of N candidates:
    ``max(1, (√(N/(πK)) − 1/√2)/(1 + RADIUS_TOLERANCE))``."""
    return max(1.0, (math.sqrt(n_candidates / (math.pi * k)) - math.sqrt(0.5)) / (1 + RADIUS_TOLERANCE))


def poisson_disk_indices(
    shape: tuple[int, int],
    candidates: np.ndarray,
    k: int,
    rng: np.random.Generator,
    weights: np.ndarray | None = None,
    min_distance: float | None = None,
) -> tuple[np.ndarray, float]:
    """Blue-noise choice of ``k`` of the ``candidates`` with a guaranteed pair distance.

    Parameters
    ----------
    shape : (H, W). candidates : (N,) int64 flat indices (positive weight if weighted).
    weights : (H, W) reliability: visiting order of successive draws ∝ weight; None = uniform.
    min_distance : fixed radius r in pixels; None = the largest r that still gives k.

    Returns
    -------
    (flat, r): up to k int64 flat indices in acceptance order (exactly k unless a fixed
    ``min_distance`` is too large), and the radius r; all pairs are ≥ r pixels apart.
    """
    if k == 0:
        return np.empty(0, dtype=np.int64), math.inf
    if weights is None:
        order = rng.permutation(candidates.size)
    else:
        order = _weighted_visit(weights, candidates, rng)
    visit = candidates[order]
    rows, cols = (np.ascontiguousarray(a, dtype=np.float64) for a in np.divmod(visit, shape[1]))
    h, w_ = shape

    def throw(radius: float) -> np.ndarray:
        return visit[_dart_throwing(rows, cols, h, w_, radius, k)]

    if min_distance is not None:
        radius = check_value(min_distance, MinDistance, "min_distance")
        return throw(radius), radius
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


@register_sampler("poisson-disk")
def _poisson_disk(request: SampleRequest, rng: np.random.Generator, *, weight: Weight = "uniform",
                  min_distance: MinDistance | None = None, **geometry_options: Unpack[ReliabilityOptions]):
    """K blue-noise pixels, all pairs ≥ r apart; ``weight=geometry`` visits reliable pixels first."""
    weights = pixel_weights(request, weight, geometry_options)
    candidates, what = _candidates(request, weights)
    k = request.checked_k(candidates.size, what)
    flat, radius = poisson_disk_indices(request.depth.shape, candidates, k, rng, weights, min_distance)
    if flat.size < k and not request.allow_fewer:
        raise NotEnoughPixelsError(
            f"only {flat.size} of k={k} pixels fit at min_distance={radius:g} px; "
            "lower min_distance, leave it out (the largest that fits is used), or pass allow_fewer=True",
            remedies=(Remedy("pass allow_fewer=True", "allow_fewer", "pass {flag}"),),
        )
    return flat, weights
