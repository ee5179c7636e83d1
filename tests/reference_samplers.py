"""Slow, obvious implementations of the samplers' draws, fed by the same uniforms as the kernels.

Each draw ∝ weight here takes one ``rng.random()`` u and returns the first index (in index
order) whose running sum of the drawable weights exceeds u · (their total) — the rule of the
kernels, written with NumPy cumulative sums over plain lists of candidates, without urns,
blocks or cover loops. With dyadic weights (small multiples of 1/8) every sum is exact, so a
kernel and its reference must agree index for index on the same generator state.

:func:`relaxation_law` enumerates the exact law of the Poisson-disk relaxation on tiny images.
"""

from __future__ import annotations

import math

import numpy as np

from geosparse.samplers.spatial import SHRINK_LEAST, SHRINK_MOST, allocate_quotas, stratified_grid


def draw_one(weights: np.ndarray, candidates: list[int], rng: np.random.Generator) -> int:
    """One draw ∝ ``weights`` among ``candidates`` (flat indices, ascending)."""
    w = np.array([float(weights[i]) for i in candidates])
    running = np.cumsum(w)
    target = rng.random() * running[-1]
    return candidates[int(np.searchsorted(running, target, side="right"))]


def successive_draws(weights, k: int, rng: np.random.Generator) -> list[int]:
    """``k`` successive draws ∝ the flat ``weights`` without replacement."""
    weights = np.ravel(weights)
    left = [i for i in range(weights.size) if weights[i] > 0]
    drawn = []
    for _ in range(k):
        i = draw_one(weights, left, rng)
        drawn.append(i)
        left.remove(i)
    return drawn


def stratified(weights: np.ndarray, k: int, rng: np.random.Generator, pick_max: bool = False) -> np.ndarray:
    """The stratified sampler: quotas, then per cell (row-major) its quota of draws, then a shuffle."""
    h, w = weights.shape
    row_edges, col_edges = stratified_grid((h, w), k)
    cells = [
        [
            y * w + x
            for y in range(row_edges[i], row_edges[i + 1])
            for x in range(col_edges[j], col_edges[j + 1])
            if weights[y, x] > 0
        ]
        for i in range(row_edges.size - 1)
        for j in range(col_edges.size - 1)
    ]
    quota = allocate_quotas(np.array([len(c) for c in cells]), k, rng)
    flat = weights.ravel()
    chosen = []
    for members, q in zip(cells, quota, strict=True):
        left = list(members)
        for _ in range(q):
            if pick_max:
                best = max(flat[i] for i in left)
                tied = [i for i in left if flat[i] == best]
                # the kernel's reservoir rule: the j-th tie (j ≥ 2) replaces the pick if u·j < 1
                i = tied[0]
                for j, candidate in enumerate(tied[1:], start=2):
                    if rng.random() * j < 1.0:
                        i = candidate
            else:
                i = draw_one(flat, left, rng)
            chosen.append(i)
            left.remove(i)
    return rng.permutation(np.array(chosen, dtype=np.int64))


def _d2(a: int, b: int, width: int) -> int:
    (ay, ax), (by, bx) = divmod(a, width), divmod(b, width)
    return (ay - by) ** 2 + (ax - bx) ** 2


def next_radius2(r2: float, accepted: list[int], candidates: list[int], k: int, r2_floor: float, width: int):
    """The relaxation's next r² after a maximal set ``accepted`` (None: nothing is left)."""
    factor = min(SHRINK_MOST, max(SHRINK_LEAST, math.sqrt(len(accepted) / k)))
    new = max(r2_floor, r2 * factor * factor)
    nearest = [min(_d2(i, a, width) for a in accepted) for i in candidates if i not in accepted]
    if not nearest:
        return None
    return new if max(nearest) >= new else float(max(nearest))


def dart_throwing(weights: np.ndarray, k: int, r2: float, r2_floor: float, relax: bool, rng):
    """The Poisson-disk kernel's process: draw among the candidates ≥ √r2 from all accepted."""
    width = weights.shape[1]
    flat = weights.ravel()
    candidates = [i for i in range(flat.size) if flat[i] > 0]
    accepted: list[int] = []
    while len(accepted) < k:
        open_ = [i for i in candidates if all(_d2(i, a, width) >= r2 for a in accepted)]
        if open_:
            accepted.append(draw_one(flat, open_, rng))
            continue
        if not relax:
            break
        r2 = next_radius2(r2, accepted, candidates, k, r2_floor, width)
        if r2 is None:
            break
    return accepted, r2


def relaxation_law(weights: np.ndarray, k: int, r2: float, r2_floor: float) -> dict[tuple, float]:
    """Exact law of (sorted accepted pixels, final r²) of :func:`dart_throwing` with relaxation."""
    width = weights.shape[1]
    flat = weights.ravel()
    candidates = [i for i in range(flat.size) if flat[i] > 0]
    law: dict[tuple, float] = {}

    def visit(accepted: list[int], r2: float, p: float) -> None:
        if len(accepted) == k:
            key = (tuple(sorted(accepted)), r2)
            law[key] = law.get(key, 0.0) + p
            return
        open_ = [i for i in candidates if all(_d2(i, a, width) >= r2 for a in accepted)]
        if not open_:
            visit(accepted, next_radius2(r2, accepted, candidates, k, r2_floor, width), p)
            return
        total = math.fsum(flat[i] for i in open_)
        for i in open_:
            visit(accepted + [i], r2, p * flat[i] / total)

    visit([], r2, 1.0)
    return law
