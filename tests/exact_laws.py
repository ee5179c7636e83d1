"""Exact laws of sampler draws on tiny images, by enumeration, and a test of counts against them.

The laws are written from their definitions (successive draws without replacement: each draw
takes a remaining index with probability ∝ its weight), independently of the code under test.
"""

from __future__ import annotations

import itertools
import math
from collections import Counter
from collections.abc import Callable, Iterable

import numpy as np
from scipy import stats

from geosparse import Intrinsics


def successive_draw_law(weights, k: int) -> dict[tuple[int, ...], float]:
    """P(the first ``k`` successive draws ∝ ``weights`` are i1, ..., ik), for every ordered
    k-tuple of indices of positive weight."""
    weights = [float(w) for w in np.ravel(weights)]
    positive = [i for i, w in enumerate(weights) if w > 0]
    total = math.fsum(weights[i] for i in positive)
    law = {}
    for order in itertools.permutations(positive, k):
        p, left = 1.0, total
        for i in order:
            p *= weights[i] / left
            left -= weights[i]
        law[order] = p
    return law


def law_of(outcome: Callable[[tuple[int, ...]], tuple], weights) -> dict[tuple, float]:
    """The law of ``outcome(visit order)`` when the visit order is a full sequence of
    successive draws ∝ ``weights`` (every permutation of the positive indices)."""
    positive = int(np.count_nonzero(np.ravel(weights) > 0))
    law: dict[tuple, float] = {}
    for order, p in successive_draw_law(weights, positive).items():
        key = outcome(order)
        law[key] = law.get(key, 0.0) + p
    return law


def inclusion(law: dict[tuple[int, ...], float], n: int) -> np.ndarray:
    """(n,) P(index i is among the drawn) from a law over ordered tuples."""
    prob = np.zeros(n)
    for order, p in law.items():
        prob[list(order)] += p
    return prob


def fit_p_value(outcomes: Iterable[tuple], law: dict[tuple, float], min_expected: float = 5.0) -> float:
    """Pearson χ² p-value of observed ``outcomes`` against the exact ``law``.

    Outcomes expected fewer than ``min_expected`` times are pooled (rarest first) into one
    cell; an outcome the law gives probability 0 makes the p-value 0.
    """
    counts = Counter(outcomes)
    trials = sum(counts.values())
    if any(key not in law or law[key] == 0 for key in counts):
        return 0.0
    cells = sorted(law, key=law.get)
    observed = [counts.get(key, 0) for key in cells]
    expected = [trials * law[key] for key in cells]
    pooled_observed, pooled_expected = 0, 0.0
    while expected and (expected[0] < min_expected or 0 < pooled_expected < min_expected):
        pooled_observed += observed.pop(0)
        pooled_expected += expected.pop(0)
    if pooled_expected > 0:
        observed.append(pooled_observed)
        expected.append(pooled_expected)
    return float(stats.chisquare(observed, expected).pvalue)


def tilted_plane(h: int, w: int, normal=(0.55, 0.25, -0.8), focal: float = 1.0, distance: float = 1.0):
    """A plane n·p = −distance seen by a wide-angle camera: depth, intrinsics and exact cos θ.

    With a focal length of 1 pixel the viewing rays of a few pixels spread over ±45°, so cos θ
    = |n·r|/‖r‖ (r the pixel's ray) varies strongly: on 2×3 pixels with the default normal it
    spans 0.083–0.98, a ratio of 12. Returns (depth (H, W) float32 m, Intrinsics, cos θ (H, W)
    float64).
    """
    n = np.asarray(normal, dtype=np.float64)
    n /= np.linalg.norm(n)
    cx, cy = (w - 1) / 2, (h - 1) / 2
    v, u = np.mgrid[0:h, 0:w]
    rays = np.stack([(u - cx) / focal, (v - cy) / focal, np.ones((h, w))], axis=-1)
    along = rays @ n
    assert (along < 0).all(), "every pixel must see the plane's front"
    depth = (-distance / along).astype(np.float32)
    cosine = np.abs(along) / np.linalg.norm(rays, axis=-1)
    return depth, Intrinsics(fx=focal, fy=focal, cx=cx, cy=cy), cosine
