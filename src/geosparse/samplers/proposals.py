"""Successive draws ∝ reliability that compute the reliability only of the pixels they propose.

The reliability cos^β θ lies in [0, 1], so successive draws ∝ it can be made by rejection: a
proposal is a pixel drawn uniformly from the whole image, one already drawn is rejected, and
any other pixel i is accepted with probability w_i (a uniform below w_i). Each accepted pixel
is then i with probability ∝ w_i among those not yet drawn — the successive-draw law of
docs/method.md, The sampler, exactly, whatever the acceptance rate. A draw of K = 500 from a VGA frame
needs about K / (mean reliability) proposals, a thousand or two, and only they get a normal
(:mod:`geosparse.geometry.normals_at`): a fraction of a millisecond instead of the normal map of the
whole image.

Proposals come in batches (their uniforms first, then the acceptance uniforms, all from the
caller's generator), so that their normals are solved together. After
:data:`PROPOSAL_BUDGET` · H·W proposals without K acceptances (few pixels with a positive
reliability, or a K near their number) the caller falls back to the whole map and draws the
rest from the urn: rejections carry no information about which pixel comes next, so the
continued draws keep the same law.

Only the default kind of reliability is computed this way (window mode, no optional terms);
anything else, or normals given with the request, takes the whole map.
"""

from __future__ import annotations

import numba
import numpy as np

from ..geometry import DEFAULT_BETA, DEFAULT_NORMALS, NormalOptions
from ..geometry.normals_at import cosines_at, window_geometry
from . import urn

__all__ = [
    "PROPOSAL_BUDGET",
    "CELL_PATIENCE",
    "proposal_draws",
    "window_options",
    "count_positive",
    "draw_in_cells",
]

#: Proposals per pixel of the image after which the caller takes the whole map instead: a
#: proposal's k²-point sum costs several times a pixel of the whole-image pass.
PROPOSAL_BUDGET = 0.25
#: Proposals a sample after which a stratified cell is scored whole and drawn from the urn.
CELL_PATIENCE = 8
#: Proposals solved together (the solver's chunk).
_BATCH = 128
_LEAST_BATCH = 16

_LAZY_OPTIONS = frozenset({"beta", "window", "min_points"})


def window_options(request, options: dict) -> dict | None:
    """``{"beta", "window", "min_points"}`` of the geometry ``options`` when the request's
    reliability can be computed pixel by pixel (window mode, no optional term, intrinsics
    known, no normals given for these options), else None."""
    if request.intrinsics is None or not _LAZY_OPTIONS.issuperset(options):
        return None
    window = options.get("window", DEFAULT_NORMALS.window)
    min_points = options.get("min_points", DEFAULT_NORMALS.min_points)
    if request.normals is not None and request.normals.options == NormalOptions(
        window=window, min_points=min_points
    ):
        return None  # the normals given are used, as request.surface_normals() would
    return {"beta": float(options.get("beta", DEFAULT_BETA)), "window": window, "min_points": min_points}


@numba.njit(cache=True)
def _rejection_draws(depth, xn, yn, half, min_points, ref, beta, k, budget, rng):
    """Up to ``k`` flat indices by successive draws ∝ cos^β θ over the whole image, by
    rejection from uniform proposals, stopping after ``budget`` proposals."""
    n = depth.size
    flat_depth = depth.ravel()
    taken = np.zeros(n, dtype=np.bool_)
    drawn = np.empty(k, dtype=np.int64)
    proposals = np.empty(_BATCH, dtype=np.int64)
    with_depth = np.empty(_BATCH, dtype=np.int64)
    cosines = np.empty(_BATCH, dtype=np.float32)
    exponent = np.float32(beta)
    count = used = 0
    while count < k and used < budget:
        size = min(_BATCH, max(_LEAST_BATCH, 2 * (k - count)), budget - used)
        m = 0
        for j in range(size):
            proposals[j] = rng.integers(0, n)
            if flat_depth[proposals[j]] > 0:
                with_depth[m] = proposals[j]
                m += 1
        used += size
        cosines_at(depth, xn, yn, half, min_points, ref, with_depth[:m], cosines[:m])
        m = 0
        for j in range(size):
            i = proposals[j]
            if not flat_depth[i] > 0:
                continue
            w = cosines[m] ** exponent
            m += 1
            if taken[i] or count == k:
                continue
            if rng.random() < w:
                taken[i] = True
                drawn[count] = i
                count += 1
    return drawn[:count]


def proposal_draws(request, k: int, rng: np.random.Generator, window: dict) -> np.ndarray:
    """Up to ``k`` (K,) int64 flat indices of the request's depth in draw order, successive
    draws ∝ cos^β θ made by rejection (fewer than ``k`` when the proposal budget ran out);
    ``window`` is :func:`window_options`' answer."""
    depth = request.depth
    frame = window_geometry(depth, request.intrinsics, window["window"], window["min_points"])
    budget = max(_BATCH, int(PROPOSAL_BUDGET * depth.size))
    return _rejection_draws(*frame, window["beta"], int(k), budget, rng)


# ----------------------------------------------------------------------------- stratified cells
@numba.njit(cache=True)
def _score(depth, xn, yn, half, min_points, ref, beta, pixels, cosines, cache):
    """cache[p] = cos^β θ of every flat pixel p of ``pixels`` (``cosines`` is their scratch)."""
    cosines_at(depth, xn, yn, half, min_points, ref, pixels, cosines[: pixels.size])
    exponent = np.float32(beta)
    for j in range(pixels.size):
        cache[pixels[j]] = cosines[j] ** exponent


@numba.njit(cache=True)
def _cell(row_edges, col_edges, c):
    """First row, first column and width of cell c (row-major), and its pixel count."""
    n_cols = col_edges.size - 1
    y0, x0 = row_edges[c // n_cols], col_edges[c % n_cols]
    width = col_edges[c % n_cols + 1] - x0
    return y0, x0, width, (row_edges[c // n_cols + 1] - y0) * width


@numba.njit(cache=True)
def count_positive(
    depth, xn, yn, half, min_points, ref, beta, row_edges, col_edges, least, cursor, found, cache, budget
):
    """Raise ``found[c]`` to ``least`` pixels of positive reliability in every cell c, or to all
    of them: pixels with depth are scored in the cell's raster order from ``cursor[c]`` on
    (``cursor[c]`` = the cell's size when every pixel has been looked at). Returns the pixels
    scored, or −1 once more than ``budget`` were needed."""
    flat_depth = depth.ravel()
    width = depth.shape[1]
    cells = cursor.size
    pending = np.empty(cells * least, dtype=np.int64)
    owner = np.empty(cells * least, dtype=np.int64)
    cosines = np.empty(cells * least, dtype=np.float32)
    scored = 0
    while True:
        m = 0
        for c in range(cells):
            y0, x0, cell_width, size = _cell(row_edges, col_edges, c)
            need = least - found[c]
            while need > 0 and cursor[c] < size:
                flat = (y0 + cursor[c] // cell_width) * width + x0 + cursor[c] % cell_width
                cursor[c] += 1
                if flat_depth[flat] > 0:
                    pending[m], owner[m] = flat, c
                    m += 1
                    need -= 1
        if m == 0:
            return scored
        scored += m
        if scored > budget:
            return -1
        _score(depth, xn, yn, half, min_points, ref, beta, pending[:m], cosines, cache)
        for j in range(m):
            found[owner[j]] += cache[pending[j]] > 0


@numba.njit(cache=True)
def draw_in_cells(
    depth, xn, yn, half, min_points, ref, beta, row_edges, col_edges, quota, cache, patience, rng
):
    """(Σ quota,) int64 flat indices: ``quota[c]`` successive draws ∝ cos^β θ among the pixels
    of every cell c, by rejection from uniform proposals inside the cell (``cache`` holds the
    scores known so far, −1 for unknown); a cell that needs more than ``patience`` proposals a
    sample is scored whole and drawn from the urn."""
    flat_depth = depth.ravel()
    width = depth.shape[1]
    taken = np.zeros(depth.size, dtype=np.bool_)
    chosen = np.empty(quota.sum(), dtype=np.int64)
    left = quota.copy()
    tries = np.zeros(quota.size, dtype=np.int64)
    active = np.flatnonzero(quota > 0)
    proposal = np.empty(active.size, dtype=np.int64)
    unknown = np.empty(active.size, dtype=np.int64)
    cosines = np.empty(max(active.size, 1), dtype=np.float32)
    count = 0
    while active.size:
        m = 0
        for a in range(active.size):
            y0, x0, cell_width, size = _cell(row_edges, col_edges, active[a])
            local = rng.integers(0, size)
            flat = (y0 + local // cell_width) * width + x0 + local % cell_width
            proposal[a] = flat
            if flat_depth[flat] > 0 and cache[flat] < 0:
                unknown[m] = flat
                m += 1
        _score(depth, xn, yn, half, min_points, ref, beta, unknown[:m], cosines, cache)
        for a in range(active.size):
            c, flat = active[a], proposal[a]
            tries[c] += 1
            if flat_depth[flat] > 0 and not taken[flat] and rng.random() < cache[flat]:
                taken[flat] = True
                chosen[count] = flat
                count += 1
                left[c] -= 1
            if left[c] > 0 and tries[c] > patience * quota[c]:
                count = _draw_whole_cell(
                    depth,
                    xn,
                    yn,
                    half,
                    min_points,
                    ref,
                    beta,
                    row_edges,
                    col_edges,
                    c,
                    left[c],
                    cache,
                    taken,
                    chosen,
                    count,
                    rng,
                )
                left[c] = 0
        active = active[left[active] > 0]
    return chosen[:count]


@numba.njit(cache=True)
def _draw_whole_cell(
    depth, xn, yn, half, min_points, ref, beta, row_edges, col_edges, c, k, cache, taken, chosen, count, rng
):
    """Score every pixel of cell c and append ``k`` successive draws ∝ score among those not
    taken to ``chosen`` from position ``count``; returns the new count."""
    flat_depth = depth.ravel()
    width = depth.shape[1]
    y0, x0, cell_width, size = _cell(row_edges, col_edges, c)
    unknown = np.empty(size, dtype=np.int64)
    m = 0
    for local in range(size):
        flat = (y0 + local // cell_width) * width + x0 + local % cell_width
        if flat_depth[flat] > 0 and cache[flat] < 0:
            unknown[m] = flat
            m += 1
    _score(
        depth, xn, yn, half, min_points, ref, beta, unknown[:m], np.empty(max(m, 1), dtype=np.float32), cache
    )
    weights = np.zeros(size, dtype=np.float32)
    for local in range(size):
        flat = (y0 + local // cell_width) * width + x0 + local % cell_width
        if flat_depth[flat] > 0 and not taken[flat]:
            weights[local] = cache[flat]
    for local in urn.successive_draws(weights, k, rng):
        flat = (y0 + local // cell_width) * width + x0 + local % cell_width
        taken[flat] = True
        chosen[count] = flat
        count += 1
    return count
