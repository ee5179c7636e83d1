"""The ``poisson-disk`` sampler: blue noise with a guaranteed spacing.

Blue noise (Xiong et al. 2020): **every pair of
the K pixels is at least r pixels apart**. Pixels are accepted one at a time, each drawn
uniformly (or ∝ reliability with ``weight=geometry``) among the candidates that are at
least r from every pixel accepted so far — the law of dart throwing in the order of
successive draws (weighted) without replacement. When no candidate is left (the accepted
set is maximal) before K are accepted, r shrinks and the throwing goes on among the
candidates now at least r from all accepted ones (relaxation dart throwing, McCool & Fiume
1992): see :func:`poisson_disk_indices` for the radii. The radius reported is the last
one, so the K pixels are pairwise ≥ r apart, and ``r ≥ max(1, √(N/(πK)) − 1/√2)`` with N
the drawable pixels (a maximal set of radius r covers every candidate with disks of at
most π(r + 1/√2)² pixels, so it has ≥ K pixels whenever that is ≤ N/K, and r never
shrinks below that). ``min_distance=r`` fixes r instead (plain dart throwing, which may
give fewer than K). With ``weight=geometry`` N is the number of pixels with depth, which
is known without scoring them (on the real frames it exceeds the pixels of positive
reliability by at most 4 in 285 001), and with the default kind of reliability each pixel
is scored only when it is drawn (:func:`poisson_disk_by_proposal`).
"""

from __future__ import annotations

import math
from functools import partial
from typing import Annotated

import numba
import numpy as np

from ..compat import Unpack
from ..errors import ConfigError, NotEnoughPixelsError, Remedy
from ..geometry import ReliabilityOptions
from ..geometry.normals_at import cosine_of_pixel, pixel_scratch, window_geometry
from ..options import Range, check_value
from . import urn
from .paper import geometry_weights
from .proposals import window_options
from .registry import SampleRequest, register_sampler
from .weighting import Weight, drawable_weights, pixel_weights

__all__ = [
    "MinDistance",
    "START_FACTOR",
    "SHRINK_LEAST",
    "SHRINK_MOST",
    "poisson_disk_indices",
    "poisson_disk_by_proposal",
    "poisson_disk_radius_bound",
    "poisson_disk_start_radius",
    "throw_darts",
]

#: The Poisson-disk radius starts at START_FACTOR · √(N/K): above the ≈ 0.83 · √(N/K) at which
#: random dart throwing jams with K points in the plane (jamming coverage 0.547 of disks of
#: radius r/2), so the first maximal set has fewer than K points and the relaxation fills it.
START_FACTOR = 0.9
#: After a maximal set of M < K points at radius r the radius becomes
#: r · clip(√(M/K), SHRINK_LEAST, SHRINK_MOST): the scale at which M points of that density
#: would be K, in steps of at least 1 % (the old bisection's precision) and at most 15 %.
SHRINK_LEAST, SHRINK_MOST = 0.85, 0.99

#: A fixed Poisson-disk radius, in pixels.
MinDistance = Annotated[float, Range(1)]


@numba.njit(cache=True)
def _disk_spans(r2):
    """(reach + 1,) int64: for each row offset dy, the largest column offset s with
    dy² + s² < r2 (−1 where there is none): the open disk of squared radius r2, row by row."""
    reach = int(math.sqrt(r2))
    spans = np.empty(reach + 1, dtype=np.int64)
    for dy in range(reach + 1):
        span = int(math.sqrt(max(r2 - dy * dy, 0.0)))
        while span >= 0 and dy * dy + span * span >= r2:
            span -= 1
        spans[dy] = span
    return spans


@numba.njit(cache=True, fastmath={"reassoc", "nsz"})
def _cover(state, nearest, i, spans, width) -> int:
    """Take out of the urn every pixel of the disk ``spans`` (:func:`_disk_spans`) around
    pixel ``i`` (``i`` included) and lower their ``nearest`` squared distances to it; returns
    how many were in the urn.

    The urn's block and group sums lose the weights taken out by subtraction, row segment by
    row segment (recomputing the blocks, or calling a function per row, costs more than the
    work)."""
    live, block_sum, group_sum = state
    height = nearest.size // width
    y, x = i // width, i % width
    reach = spans.size - 1
    removed = 0
    for yy in range(max(0, y - reach), min(height, y + reach + 1)):
        dy2 = (yy - y) * (yy - y)
        span = spans[abs(yy - y)]
        if span < 0:
            continue
        first, last = yy * width + max(0, x - span), yy * width + min(width - 1, x + span)
        offset = np.int32(first - yy * width - x)
        base = np.int32(dy2)
        start = first
        while start <= last:
            b = start // urn.BLOCK
            stop = min(last, (b + 1) * urn.BLOCK - 1)
            lost = 0.0
            # views indexed from 0: the compiler then knows no index is negative (no wraparound)
            near, weights = nearest[start : stop + 1], live[start : stop + 1]
            dx0 = offset + np.int32(start - first)
            for j in range(stop + 1 - start):
                dx = dx0 + np.int32(j)
                near[j] = min(near[j], base + dx * dx)
                w = weights[j]
                lost += np.float64(w)
                removed += w > 0
                weights[j] = 0
            block_sum[b] -= lost
            group_sum[b // urn.GROUP] -= lost
            start = stop + 1
    return removed


@numba.njit(cache=True, fastmath={"reassoc", "nsz"})
def _reopen(state, weights, nearest, r2) -> tuple[int, int]:
    """Put back into the urn every pixel of positive weight at least √r2 from all accepted
    pixels; returns how many there are, and the largest ``nearest`` of a positive pixel."""
    live, block_sum, group_sum = state
    count = 0
    farthest = np.int32(0)
    # integer squared distances: d2 ≥ r2 exactly when d2 ≥ ⌈r2⌉
    threshold = np.int32(min(math.ceil(r2), np.iinfo(np.int32).max))
    for b in range(block_sum.size):
        lo, hi = b * urn.BLOCK, min(live.size, (b + 1) * urn.BLOCK)
        block_weights, block_nearest, block_live = weights[lo:hi], nearest[lo:hi], live[lo:hi]
        total = 0.0
        for j in range(hi - lo):
            w = block_weights[j]
            d2 = block_nearest[j]
            positive = w > 0
            is_open = positive & (d2 >= threshold)
            w = w if is_open else 0
            block_live[j] = w
            total += np.float64(w)
            count += is_open
            farthest = max(farthest, d2 if positive else np.int32(0))
        block_sum[b] = total
    urn.refresh_groups(state, 0, group_sum.size - 1)
    return count, farthest


@numba.njit(cache=True)
def _score_of(frame, beta, i, scratch):
    """cos^β θ of flat pixel ``i`` of the frame (:func:`~geosparse.geometry.normals_at.window_geometry`)."""
    depth, xn, yn, half, min_points, ref = frame
    return cosine_of_pixel(depth, xn, yn, half, min_points, ref, i, scratch) ** np.float32(beta)


@numba.njit(cache=True)
def _kept(state, envelope, score, frame, beta, i, scratch, rng) -> bool:
    """Whether the drawn pixel ``i`` is accepted: always where its live weight is its score,
    else with probability score / live weight (scored now if ``score`` does not hold it yet),
    and a rejected pixel's weight becomes its score."""
    w = score[i]
    if w < 0:
        w = _score_of(frame, beta, i, scratch)
        score[i] = w
    bound = state[0][i]
    if not w < bound or rng.random() * bound < w:
        return True
    envelope[i] = w
    urn.set_weight(state, i, w)
    return False


@numba.njit(cache=True)
def _relaxed_dart_throwing(
    envelope, score, frame, beta, width, k, r2, r2_floor, relax, shrink_least, shrink_most, rng
):
    """Up to ``k`` flat indices of positive weight, pairwise ≥ √r2 apart, in acceptance order,
    and the final r². Each pixel is drawn ∝ weight among the positive ones at least √r2 from
    all accepted; with ``relax``, a maximal set of fewer than k shrinks r² (never below
    ``r2_floor`` by a shrink step) and the throwing goes on.

    The weights are known where ``score`` ≥ 0 (then ``envelope`` holds them: pass the weights
    as both); elsewhere ``envelope`` is an upper bound and a drawn pixel is scored by
    ``frame`` (:func:`~geosparse.geometry.normals_at.window_geometry`) and ``beta``, and kept by
    rejection (:func:`_kept`). A round ends when no pixel of positive weight is open, as with
    the weights themselves; a reopening that let in only pixels of weight 0 accepts nothing and
    is treated as the reopening that lets in none (a jump to the largest distance below)."""
    state = urn.new_urn(envelope)
    scratch = pixel_scratch()
    nearest = np.full(envelope.size, np.iinfo(np.int32).max, dtype=np.int32)
    in_urn = np.count_nonzero(state[0])
    accepted = np.empty(k, dtype=np.int64)
    count = 0
    reopened = False
    while True:
        spans = _disk_spans(r2)
        start = count
        while count < k and in_urn > 0:
            i = urn.draw(state, rng.random())
            if i < 0:  # missed by rounding (or sums a few ulps off 0): exact sums, new uniform
                urn.fill(state)
                continue
            if not _kept(state, envelope, score, frame, beta, i, scratch, rng):
                in_urn -= state[0][i] == 0
                continue
            accepted[count] = i
            count += 1
            in_urn -= _cover(state, nearest, i, spans, width)
        if count == k or not relax:
            break
        if reopened and count == start:
            # the last reopening let in only pixels of weight 0 (now known): as far as the law
            # goes it let in none, so no shrink; this reopening lets in none either
            in_urn, farthest = _reopen(state, envelope, nearest, r2)
        else:
            factor = min(shrink_most, max(shrink_least, math.sqrt(count / k)))
            r2 = max(min(r2_floor, r2), r2 * factor * factor)
            in_urn, farthest = _reopen(state, envelope, nearest, r2)
        if in_urn == 0:
            # farthest over the bounds: a pixel of unknown weight 0 beyond the drawable ones only
            # lets in itself, is rejected, and the next jump goes on from where the weights would
            if farthest == 0:
                break  # every drawable pixel is accepted
            # no squared pixel distance lies in [r2, old r2): go straight to the largest one below
            r2 = float(farthest)
            in_urn, _ = _reopen(state, envelope, nearest, r2)
        reopened = True
    return accepted[:count], r2


def poisson_disk_radius_bound(n_candidates: int, k: int) -> float:
    """The least radius (pixels) the Poisson-disk sampler reaches for K of N candidates:
    ``max(1, √(N/(πK)) − 1/√2)``; a maximal set at this radius has at least K pixels."""
    return max(1.0, math.sqrt(n_candidates / (math.pi * k)) - math.sqrt(0.5))


def poisson_disk_start_radius(shape: tuple[int, int], n_candidates: int, k: int) -> float:
    """The radius the relaxation starts from: START_FACTOR · √(N/K), between
    :func:`poisson_disk_radius_bound` and the image diagonal."""
    bound = poisson_disk_radius_bound(n_candidates, k)
    return max(bound, min(math.hypot(*shape), START_FACTOR * math.sqrt(n_candidates / k)))


def poisson_disk_indices(
    weights: np.ndarray,
    k: int,
    rng: np.random.Generator,
    min_distance: float | None = None,
    *,
    schedule_pixels: int | None = None,
) -> tuple[np.ndarray, float]:
    """Blue-noise choice of ``k`` pixels of positive ``weights`` with a guaranteed pair distance.

    Pixels are accepted one at a time, each drawn ∝ weight among the positive pixels at least
    r from every accepted one (with equal weights: uniformly), until k are accepted or none is
    left. With ``min_distance`` r is fixed. Otherwise r starts at
    :func:`poisson_disk_start_radius`, and whenever no pixel is left with M < k accepted, r
    becomes ``max(bound, r · clip(√(M/k), SHRINK_LEAST, SHRINK_MOST))`` (bound =
    :func:`poisson_disk_radius_bound`; if no pixel distance lies between the new and the old r,
    the largest one below the old r) and the pixels at least r from all accepted ones are
    drawn from again. All accepted pixels are ≥ the final r apart, since r only shrinks.

    Parameters
    ----------
    weights : (H, W) non-negative weights (the valid mask as uint8 for uniform draws).
    min_distance : fixed radius r in pixels; None = the relaxation above, which always
        reaches k when k ≤ the number of positive weights.
    schedule_pixels : the N of the radii (default: the number of positive weights); the
        geometry-weighted sampler gives the pixels with depth, which it knows without scoring
        them.

    Returns
    -------
    (flat, r): up to k int64 flat indices in acceptance order (exactly k unless a fixed
    ``min_distance`` is too large), and the radius r; all pairs are ≥ r pixels apart.
    """
    if k == 0:
        return np.empty(0, dtype=np.int64), math.inf
    weights = np.ascontiguousarray(weights)
    n_candidates = int(np.count_nonzero(weights > 0)) if schedule_pixels is None else int(schedule_pixels)
    flat = weights.ravel()
    return throw_darts(flat, flat, _NO_FRAME, 1.0, weights.shape, n_candidates, k, rng, min_distance)


#: The frame of a throw whose weights are all known (nothing is scored).
_NO_FRAME = (
    np.zeros((1, 1), np.float32),
    np.zeros(1, np.float32),
    np.zeros(1, np.float32),
    0,
    0,
    np.zeros(3),
)


def throw_darts(envelope, score, frame, beta, shape, n_candidates, k, rng, min_distance):
    """:func:`poisson_disk_indices` over flat ``envelope`` and ``score``
    (:func:`_relaxed_dart_throwing`), with the radii of N = ``n_candidates``."""
    height, width = shape
    if height * height + width * width >= 2**31:
        raise ConfigError(
            f"poisson-disk keeps squared pixel distances in int32; {width}x{height} is too large"
        )
    if min_distance is not None:
        radius = check_value(min_distance, MinDistance, "min_distance")
        floor = radius
    else:
        radius = poisson_disk_start_radius(shape, n_candidates, k)
        floor = poisson_disk_radius_bound(n_candidates, k)
    flat, r2 = _relaxed_dart_throwing(
        envelope,
        score,
        frame,
        float(beta),
        width,
        int(k),
        radius * radius,
        floor * floor,
        min_distance is None,
        SHRINK_LEAST,
        SHRINK_MOST,
        rng,
    )
    if k == 1 and min_distance is None:
        return flat, math.hypot(height, width)  # no pair: any radius holds
    return flat, math.sqrt(r2)


def poisson_disk_by_proposal(
    request: SampleRequest, k: int, rng: np.random.Generator, window: dict, min_distance: float | None = None
) -> tuple[np.ndarray, float]:
    """:func:`poisson_disk_indices` ∝ cos^β θ with normals only for the pixels drawn: every
    pixel with depth enters the urn with the bound 1 and is scored when it is drawn (kept with
    probability cos^β θ, else its weight becomes that); N of the radii = the pixels with depth.
    ``window`` is :func:`.proposals.window_options`' answer."""
    depth = request.depth
    frame = window_geometry(depth, request.intrinsics, window["window"], window["min_points"])
    envelope = request.valid.astype(np.float32).ravel()
    score = np.full(depth.size, -1, dtype=np.float32)
    return throw_darts(
        envelope,
        score,
        frame,
        window["beta"],
        depth.shape,
        int(np.count_nonzero(envelope)),
        k,
        rng,
        min_distance,
    )


@register_sampler("poisson-disk")
def _poisson_disk(
    request: SampleRequest,
    rng: np.random.Generator,
    *,
    weight: Weight = "uniform",
    min_distance: MinDistance | None = None,
    **geometry_options: Unpack[ReliabilityOptions],
):
    """K blue-noise pixels, all pairs ≥ r apart; ``weight=geometry`` draws reliable pixels first."""
    window = window_options(request, geometry_options) if weight == "geometry" else None
    if window is not None:
        start = rng.bit_generator.state
        flat, radius = poisson_disk_by_proposal(request, request.k, rng, window, min_distance)
        if flat.size == request.k:
            return flat, partial(geometry_weights, request, **geometry_options)
        if min_distance is None:  # fewer than K drawable pixels (no chance in it): the whole map decides
            rng.bit_generator.state = start
            window = None
    weights = pixel_weights(request, weight, geometry_options)
    drawable, available, what = drawable_weights(request, weights)
    k = request.checked_k(available, what)
    if window is None:
        schedule = None if weights is None else int(np.count_nonzero(request.valid))
        flat, radius = poisson_disk_indices(drawable, k, rng, min_distance, schedule_pixels=schedule)
    if flat.size < k and not request.allow_fewer:
        raise NotEnoughPixelsError(
            f"only {flat.size} of k={k} pixels fit at min_distance={radius:g} px; "
            "lower min_distance, leave it out (the radius then shrinks until k fit), or pass "
            "allow_fewer=True",
            remedies=(Remedy("pass allow_fewer=True", "allow_fewer", "pass {flag}"),),
        )
    return flat, weights
