"""A weighted urn for numba kernels: draw an index ∝ its weight among those still in the urn,
and take indices out, each in O(N^⅓) time after an O(N) fill.

The urn over N weights holds its own copy ``live`` of them, 0 for every index not (or no
longer) in the urn, and the sums of ``live`` over blocks of :data:`BLOCK` consecutive indices
and over groups of :data:`GROUP` blocks. A draw with a uniform u ∈ [0, 1) goes down the three
levels to the index where the running sum of the live weights first exceeds u · (their
total): index i comes out with probability live_i / Σ live, which is the successive-draw law
of docs/method.md, The sampler when the drawn index is taken out and the next draw starts afresh. At VGA a
draw reads ≈ 75 group sums, ≤ 64 block sums and ≤ 64 weights, instead of one random key per
weight.

Taking one index out (:func:`take_out`) zeroes it and recomputes the sums of its block and
group from ``live``. A kernel that takes many indices out at a time (the Poisson-disk cover)
may instead zero them and subtract their weights from the sums, which can leave an emptied
block a few ulps away from 0. The
sums are float64 (the weights may be float32) and may be vectorised, so their order of
additions differs from a draw's running sum. Either way rounding can make a draw miss every
index (probability ~1e-16 a draw): :func:`draw` then returns :data:`MISSED`, and the caller
refills the sums exactly (:func:`fill`) and draws again with a new uniform, which keeps the
law exact to rounding.

The state is a tuple ``(live, block_sum, group_sum)``.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "BLOCK",
    "GROUP",
    "MISSED",
    "EMPTY",
    "new_urn",
    "fill",
    "draw",
    "take_out",
    "set_weight",
    "successive_draws",
]

#: Indices per block and blocks per group: 64 × 64 = 4096 indices a group, ≈ 75 groups at VGA.
BLOCK = 64
GROUP = 64
#: What :func:`draw` returns when rounding missed every index, and when the urn is empty.
MISSED = -1
EMPTY = -2

# Sums may be reassociated (vectorised); nothing here relies on NaN or infinity.
_SUMS = {"reassoc", "nsz"}


@numba.njit(cache=True, fastmath=_SUMS)
def _block_total(live, b: int) -> float:
    total = 0.0
    for i in range(b * BLOCK, min(live.size, (b + 1) * BLOCK)):
        total += np.float64(live[i])
    return total


@numba.njit(cache=True, fastmath=_SUMS)
def _group_total(block_sum, g: int) -> float:
    total = 0.0
    for b in range(g * GROUP, min(block_sum.size, (g + 1) * GROUP)):
        total += block_sum[b]
    return total


@numba.njit(cache=True)
def refresh_blocks(urn, first: int, last: int) -> None:
    """Recompute the sums of blocks ``first..last`` (inclusive) from ``live``; the sums of
    their groups must be recomputed (:func:`refresh_groups`) before the next draw."""
    live, block_sum, _ = urn
    for b in range(first, last + 1):
        block_sum[b] = _block_total(live, b)


@numba.njit(cache=True)
def refresh_groups(urn, first: int, last: int) -> None:
    """Recompute the sums of groups ``first..last`` (inclusive) from their block sums."""
    _, block_sum, group_sum = urn
    for g in range(first, last + 1):
        group_sum[g] = _group_total(block_sum, g)


@numba.njit(cache=True)
def fill(urn) -> None:
    """Recompute every sum after the caller rewrote ``live``."""
    refresh_blocks(urn, 0, urn[1].size - 1)
    refresh_groups(urn, 0, urn[2].size - 1)


@numba.njit(cache=True)
def new_urn(weights):
    """The urn holding every index of positive weight of the flat ``weights`` (not changed)."""
    n_blocks = (weights.size + BLOCK - 1) // BLOCK
    urn = (
        np.maximum(weights, 0),
        np.empty(n_blocks, dtype=np.float64),
        np.empty((n_blocks + GROUP - 1) // GROUP, dtype=np.float64),
    )
    fill(urn)
    return urn


@numba.njit(cache=True)
def draw(urn, u: float) -> int:
    """The live index at which the running sum of live weights first exceeds ``u`` times their
    total (u ∈ [0, 1)), or :data:`EMPTY` / :data:`MISSED`. Leaves the urn unchanged."""
    live, block_sum, group_sum = urn
    total = 0.0
    for g in range(group_sum.size):
        total += group_sum[g]
    if not total > 0.0:
        return EMPTY
    target = u * total
    below = 0.0
    g = 0
    while g < group_sum.size and not target < below + group_sum[g]:
        below += group_sum[g]
        g += 1
    if g == group_sum.size:
        return MISSED
    target -= below
    below = 0.0
    b = g * GROUP
    last_block = min(block_sum.size, b + GROUP)
    while b < last_block and not target < below + block_sum[b]:
        below += block_sum[b]
        b += 1
    if b == last_block:
        return MISSED
    target -= below
    below = 0.0
    for i in range(b * BLOCK, min(live.size, (b + 1) * BLOCK)):
        w = live[i]
        if w > 0:
            below += w
            if target < below:
                return i
    return MISSED


@numba.njit(cache=True)
def take_out(urn, i: int) -> None:
    """Take the index ``i`` out of the urn."""
    set_weight(urn, i, 0)


@numba.njit(cache=True)
def set_weight(urn, i: int, weight) -> None:
    """Give the index ``i`` the live weight ``weight`` (0 takes it out)."""
    urn[0][i] = weight
    refresh_blocks(urn, i // BLOCK, i // BLOCK)
    refresh_groups(urn, i // (BLOCK * GROUP), i // (BLOCK * GROUP))


@numba.njit(cache=True)
def successive_draws(weights, k: int, rng):
    """Up to ``k`` successive draws ∝ the flat ``weights`` without replacement, in draw order
    (all of positive weight for k < 0), one ``rng.random()`` a draw; fewer only when fewer
    weights are positive. The one weighted draw of the package: every sampler that draws ∝
    weight calls this or, for the Poisson-disk cover, :func:`draw` and :func:`take_out`."""
    state = new_urn(weights)
    drawn = np.empty(weights.size if k < 0 else k, dtype=np.int64)
    count = 0
    while count < drawn.size:
        i = draw(state, rng.random())
        if i == EMPTY:
            break
        if i == MISSED:  # rounding: draw again with a new uniform
            continue
        drawn[count] = i
        count += 1
        take_out(state, i)
    return drawn[:count]
