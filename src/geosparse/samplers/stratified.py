"""The ``stratified`` sampler: K pixels spread over ≈ K equal cells.

``stratified``: the image is cut into ≈ K cells of (nearly) equal area on an aspect-aware
  grid; every cell with drawable pixels gets ⌊K/C⌋ or ⌈K/C⌉ samples (C such cells, the
  extra ones to cells chosen uniformly at random), a cell with fewer drawable pixels than
  its share hands the rest to the other cells, again uniformly at random, so empty cells
  bias nothing. Inside a cell the pixels are drawn uniformly (default), by successive draws
  ∝ reliability (``weight=geometry``), or the most reliable are taken, ties at random
  (``weight=geometry,pick=max``). When K ≤ C every cell receives at most one sample. One
  pass counts the drawable pixels of each cell, a second draws inside the cells that have
  a quota. With ``weight=geometry`` and the default kind of reliability the cells are scored
  only where the counts bind and the draws inside them are made by rejection
  (:func:`stratified_by_proposal`): the same law, with normals for a few pixels a cell.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Literal

import numba
import numpy as np

from ..compat import Unpack
from ..errors import ConfigError, NotEnoughPixelsError
from ..geometry import ReliabilityOptions
from ..geometry.normals_at import window_geometry
from . import urn
from .paper import geometry_weights
from .proposals import CELL_PATIENCE, PROPOSAL_BUDGET, count_positive, draw_in_cells, window_options
from .registry import SampleRequest, register_sampler
from .weighting import Weight, drawable_weights, pixel_weights

__all__ = [
    "stratified_grid",
    "cell_of",
    "allocate_quotas",
    "stratified_indices",
    "stratified_by_proposal",
]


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


@numba.njit(cache=True)
def _cell_capacity(weights, row_edges, col_edges):
    """(C,) int64 number of positive weights in each cell (row-major)."""
    n_cols = col_edges.size - 1
    capacity = np.zeros((row_edges.size - 1) * n_cols, dtype=np.int64)
    for i in range(row_edges.size - 1):
        for y in range(row_edges[i], row_edges[i + 1]):
            for j in range(n_cols):
                count = 0
                for x in range(col_edges[j], col_edges[j + 1]):
                    count += weights[y, x] > 0
                capacity[i * n_cols + j] += count
    return capacity


@numba.njit(cache=True)
def _best_in_cell(weights, taken, rows, cols, rng) -> int:
    """The untaken positive pixel of the cell with the largest weight, ties uniformly at random
    (the j-th tied pixel in raster order replaces the pick with probability 1/j)."""
    width = weights.shape[1]
    best_weight = weights[rows[0], cols[0]] * 0
    for y in range(rows[0], rows[1]):
        for x in range(cols[0], cols[1]):
            if not taken[y, x]:
                best_weight = max(best_weight, weights[y, x])
    best, ties = -1, 0
    for y in range(rows[0], rows[1]):
        for x in range(cols[0], cols[1]):
            if weights[y, x] == best_weight and not taken[y, x]:
                ties += 1
                if ties == 1 or rng.random() * ties < 1.0:
                    best = y * width + x
    return best


@numba.njit(cache=True)
def _draw_in_cells(weights, row_edges, col_edges, quota, pick_max, rng):
    """(Σ quota,) int64 flat indices: ``quota[c]`` pixels of every cell c, cell by cell, by
    successive draws ∝ weight over the cell's pixels in raster order (or its best pixels)."""
    width = weights.shape[1]
    taken = np.zeros(weights.shape, dtype=np.bool_)
    chosen = np.empty(quota.sum(), dtype=np.int64)
    n_cols = col_edges.size - 1
    count = 0
    for c in range(quota.size):
        if quota[c] == 0:
            continue
        rows = row_edges[c // n_cols : c // n_cols + 2]
        cols = col_edges[c % n_cols : c % n_cols + 2]
        if pick_max:
            for _ in range(quota[c]):
                flat = _best_in_cell(weights, taken, rows, cols, rng)
                taken[flat // width, flat % width] = True
                chosen[count] = flat
                count += 1
            continue
        cell_width = cols[1] - cols[0]
        cell = weights[rows[0] : rows[1], cols[0] : cols[1]].copy().ravel()
        for local in urn.successive_draws(cell, quota[c], rng):
            chosen[count] = (rows[0] + local // cell_width) * width + cols[0] + local % cell_width
            count += 1
    return chosen


def stratified_indices(
    weights: np.ndarray, k: int, rng: np.random.Generator, pick: str = "random"
) -> np.ndarray:
    """``k`` distinct flat indices of positive ``weights``, spread over :func:`stratified_grid`.

    Parameters
    ----------
    weights : (H, W) non-negative weights; the drawable pixels are those > 0. Equal weights
        (e.g. the valid mask as uint8) give uniform picks inside each cell.
    pick : ``"random"`` (successive draws ∝ weight inside a cell) or ``"max"`` (the highest
        weights of the cell, ties broken at random).

    Returns (k,) int64 in random order.
    """
    if pick not in ("random", "max"):
        raise ConfigError(f"pick must be 'random' or 'max', got {pick!r}")
    if k == 0:
        return np.empty(0, dtype=np.int64)
    weights = np.ascontiguousarray(weights)
    row_edges, col_edges = stratified_grid(weights.shape, k)
    quota = allocate_quotas(_cell_capacity(weights, row_edges, col_edges), k, rng)
    chosen = _draw_in_cells(weights, row_edges, col_edges, quota, pick == "max", rng)
    return rng.permutation(chosen)


def stratified_by_proposal(
    request: SampleRequest, k: int, rng: np.random.Generator, window: dict
) -> np.ndarray | None:
    """:func:`stratified_indices` ∝ cos^β θ with normals only where needed, or None when the
    whole map is needed (fewer than ``k`` drawable pixels, or a budget of scored pixels spent).

    The quotas need each cell's count of pixels of positive reliability only where it binds:
    every cell is scored (in raster order) until ``least`` such pixels are found or none is
    left, and the quotas are allocated with those counts; if a cell that was not scored to the
    end got a quota of ``least``, ``least`` doubles and the allocation is made again from the
    same generator state. The quotas are therefore those of the exact counts, and inside the
    cells the draws are made by rejection (:func:`.proposals.draw_in_cells`).
    ``window`` is :func:`.proposals.window_options`' answer.
    """
    depth = request.depth
    frame = window_geometry(depth, request.intrinsics, window["window"], window["min_points"])
    beta = window["beta"]
    row_edges, col_edges = stratified_grid(depth.shape, k)
    sizes = (np.diff(row_edges)[:, None] * np.diff(col_edges)[None, :]).ravel()
    cache = np.full(depth.size, -1, dtype=np.float32)
    cursor, found = np.zeros(sizes.size, dtype=np.int64), np.zeros(sizes.size, dtype=np.int64)
    budget = int(PROPOSAL_BUDGET * depth.size)
    least = k // sizes.size + 2
    start = rng.bit_generator.state
    while True:
        scored = count_positive(*frame, beta, row_edges, col_edges, least, cursor, found, cache, budget)
        if scored < 0:
            return None
        budget -= scored
        partly = cursor < sizes
        if found.sum() < k:
            if not partly.any():
                return None
        else:
            rng.bit_generator.state = start
            quota = allocate_quotas(found, k, rng)
            if not (quota[partly] >= least).any():
                break
        least *= 2
    chosen = draw_in_cells(*frame, beta, row_edges, col_edges, quota, cache, CELL_PATIENCE, rng)
    return rng.permutation(chosen)


@register_sampler("stratified")
def _stratified(
    request: SampleRequest,
    rng: np.random.Generator,
    *,
    weight: Weight = "uniform",
    pick: Literal["random", "max"] = "random",
    **geometry_options: Unpack[ReliabilityOptions],
):
    """K pixels spread over ≈ K equal cells; ``weight=geometry``, ``pick=max`` choose inside cells."""
    if pick == "max" and weight != "geometry":
        raise ConfigError("pick=max takes the most reliable pixel of a cell; it needs weight=geometry")
    window = window_options(request, geometry_options) if (weight, pick) == ("geometry", "random") else None
    chosen = None if window is None else stratified_by_proposal(request, request.k, rng, window)
    if chosen is not None:
        return chosen, partial(geometry_weights, request, **geometry_options)
    weights = pixel_weights(request, weight, geometry_options)
    drawable, available, what = drawable_weights(request, weights)
    k = request.checked_k(available, what)
    return stratified_indices(drawable, k, rng, pick), weights
