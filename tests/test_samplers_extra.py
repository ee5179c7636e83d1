"""Contracts and properties of the samplers of geosparse.samplers.spatial and .baselines."""

from __future__ import annotations

import itertools
import math

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geosparse import ConfigError, Intrinsics, NotEnoughPixelsError, estimate_normals, sample
from geosparse.evaluation.metrics import coverage_distance
from geosparse.geometry import angle_score
from geosparse.samplers.baselines import grey_gradient_magnitude, mixture_weights
from geosparse.samplers.spatial import (
    allocate_quotas,
    cell_of,
    poisson_disk_indices,
    poisson_disk_radius_bound,
    poisson_disk_start_radius,
    stratified_grid,
    stratified_indices,
)

from . import reference_samplers
from .exact_laws import fit_p_value, law_of, successive_draw_law, tilted_plane

EXACT_SAMPLERS = [
    "stratified",
    "stratified:weight=geometry",
    "stratified:weight=geometry,pick=max",
    "poisson-disk",
    "poisson-disk:weight=geometry",
    "stereo",
    "mixture",
    "mixture:lam=0",
    "mixture:lam=1",
]
# stereo and pick=max are deterministic apart from ties and (pick=max) which cells get extras.
RANDOM_SAMPLERS = [
    s for s in EXACT_SAMPLERS if s not in ("stereo", "stratified:weight=geometry,pick=max")
] + ["bernoulli"]


def bumpy_scene(h: int, w: int, seed: int = 0, hole_fraction: float = 0.2):
    """Depth of a wavy surface (varied normals) with random holes, its intrinsics and an RGB image."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:h, 0:w]
    depth = (1.5 + 0.3 * np.sin(cols / 3.0) + 0.2 * np.cos(rows / 4.0)).astype(np.float32)
    depth[rng.random((h, w)) < hole_fraction] = 0
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    intr = Intrinsics(fx=0.8 * w, fy=0.8 * w, cx=(w - 1) / 2, cy=(h - 1) / 2)
    return depth, intr, rgb


@pytest.fixture()
def serial_numba():
    """Thousands of draws on a tiny image: waking numba's thread pool for each one costs
    milliseconds on a busy machine, a serial kernel microseconds."""
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(threads)


def drawable(result, depth) -> np.ndarray:
    """Pixels a result may hold: valid depth, and positive weight for weighted samplers."""
    ok = depth > 0
    if result.weights is not None and result.sampler != "stereo":
        ok &= result.weights > 0
    return ok


# ----------------------------------------------------------------------------- contracts
@pytest.mark.parametrize("spec", EXACT_SAMPLERS)
@settings(max_examples=15, deadline=None)
@given(
    h=st.integers(8, 24),
    w=st.integers(8, 24),
    scene_seed=st.integers(0, 10**6),
    k_frac=st.floats(0.01, 0.5),
    seed=st.integers(0, 2**32 - 1),
)
def test_exact_k_distinct_valid_and_deterministic(spec, h, w, scene_seed, k_frac, seed):
    depth, intr, rgb = bumpy_scene(h, w, scene_seed)
    normals = estimate_normals(depth, intr)
    drawable_count = int(np.count_nonzero(angle_score(normals) > 0))
    k = max(1, int(k_frac * drawable_count))
    if drawable_count == 0:
        return
    first = sample(depth, k, sampler=spec, intrinsics=intr, seed=seed, rgb=rgb, normals=normals)
    again = sample(depth, k, sampler=spec, intrinsics=intr, seed=seed, rgb=rgb, normals=normals)
    assert first.k == k
    flat = first.rows * w + first.cols
    assert np.unique(flat).size == k
    assert drawable(first, depth)[first.rows, first.cols].all()
    np.testing.assert_array_equal(first.rows, again.rows)
    np.testing.assert_array_equal(first.cols, again.cols)
    np.testing.assert_array_equal(first.depth[first.rows, first.cols], depth[first.rows, first.cols])


@pytest.mark.parametrize("spec", RANDOM_SAMPLERS)
def test_different_seeds_give_different_samples(spec):
    depth, intr, rgb = bumpy_scene(40, 48, 1)
    draws = {
        tuple(sample(depth, 30, sampler=spec, intrinsics=intr, seed=s, rgb=rgb).mask.ravel())
        for s in range(4)
    }
    assert len(draws) > 1


@pytest.mark.parametrize("spec", EXACT_SAMPLERS + ["bernoulli"])
def test_too_many_samples_raise_or_take_all(spec):
    depth, intr, rgb = bumpy_scene(10, 12, 2, hole_fraction=0.5)
    with pytest.raises(NotEnoughPixelsError):
        sample(depth, depth.size, sampler=spec, intrinsics=intr, seed=0, rgb=rgb)
    taken = sample(depth, depth.size, sampler=spec, intrinsics=intr, seed=0, rgb=rgb, allow_fewer=True)
    assert taken.k == int(np.count_nonzero(drawable(taken, depth)))


# ----------------------------------------------------------------------------- bernoulli
def test_bernoulli_count_is_binomial():
    depth, intr, _ = bumpy_scene(12, 20, 3)
    n = int(np.count_nonzero(depth))
    k, trials = 40, 3000
    counts = np.array([sample(depth, k, sampler="bernoulli", seed=s).k for s in range(trials)])
    variance = k * (1 - k / n)
    # Mean within 4 standard errors; sample variance within 10 % (its relative SE is ~2.6 % here).
    assert abs(counts.mean() - k) < 4 * math.sqrt(variance / trials)
    assert abs(counts.var(ddof=1) / variance - 1) < 0.10


def test_bernoulli_keeps_every_valid_pixel_with_the_same_probability():
    depth, _, _ = bumpy_scene(6, 8, 4)
    n = int(np.count_nonzero(depth))
    k, trials = 10, 3000
    hits = sum(sample(depth, k, sampler="bernoulli", seed=s).mask.astype(int) for s in range(trials))
    p = k / n
    assert (hits[depth == 0] == 0).all()
    assert np.abs(hits[depth > 0] / trials - p).max() < 5 * math.sqrt(p * (1 - p) / trials)


# ----------------------------------------------------------------------------- stratified
@settings(max_examples=200, deadline=None)
@given(h=st.integers(4, 200), w=st.integers(4, 200), k=st.integers(1, 500))
def test_stratified_grid_has_about_k_nearly_square_cells(h, w, k):
    row_edges, col_edges = stratified_grid((h, w), k)
    n_rows, n_cols = row_edges.size - 1, col_edges.size - 1
    assert row_edges[0] == 0 and row_edges[-1] == h and col_edges[0] == 0 and col_edges[-1] == w
    assert (np.diff(row_edges) >= 1).all() and (np.diff(col_edges) >= 1).all()
    if k <= h * w and n_rows < h and n_cols < w:
        assert k <= n_rows * n_cols < k + max(n_rows, n_cols)
    ideal = math.sqrt(k * h / w)
    ideal_cols = math.sqrt(k * w / h)
    if 2 <= min(ideal, ideal_cols) and ideal + 1 < h and ideal_cols + 1 < w:
        aspect = (h / n_rows) / (w / n_cols)
        assert 0.5 <= aspect <= 2


@settings(max_examples=40, deadline=None)
@given(
    h=st.integers(6, 40),
    w=st.integers(6, 40),
    k_frac=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**32 - 1),
    spec=st.sampled_from(["stratified", "stratified:weight=geometry", "stratified:weight=geometry,pick=max"]),
)
def test_stratified_puts_at_most_one_point_per_cell(h, w, k_frac, seed, spec):
    rng = np.random.default_rng(seed)
    depth = (1.0 + 0.2 * rng.random((h, w))).astype(np.float32)
    intr = Intrinsics(fx=w, fy=w, cx=w / 2, cy=h / 2)
    k = max(1, int(k_frac * h * w / 9))  # cells of ≥ 3×3 pixels, so every cell has pixels with normals
    result = sample(depth, k, sampler=spec, intrinsics=intr, seed=seed)
    row_edges, col_edges = stratified_grid((h, w), k)
    per_cell = np.bincount(cell_of(result.rows, result.cols, row_edges, col_edges))
    assert result.k == k and per_cell.max() <= 1


def test_stratified_cells_get_equal_shares_and_empty_cells_hand_over():
    h, w, k = 30, 40, 12
    row_edges, col_edges = stratified_grid((h, w), k)
    depth = np.ones((h, w), dtype=np.float32)
    depth[row_edges[0] : row_edges[1], :] = 0  # the first row of cells has no depth
    open_cells = (row_edges.size - 2) * (col_edges.size - 1)
    for seed in range(20):
        result = sample(depth, k, sampler="stratified", seed=seed)
        per_cell = np.bincount(
            cell_of(result.rows, result.cols, row_edges, col_edges),
            minlength=(row_edges.size - 1) * (col_edges.size - 1),
        )
        assert per_cell[: col_edges.size - 1].sum() == 0
        shares = per_cell[col_edges.size - 1 :]
        assert shares.sum() == k and set(shares) <= {k // open_cells, k // open_cells + 1}


def test_allocate_quotas_respects_capacity_and_is_unbiased():
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(allocate_quotas(np.array([1, 10, 10, 0]), 9, rng), [1, 4, 4, 0])
    trials = 3000
    extra = np.zeros(4)
    for _ in range(trials):
        quota = allocate_quotas(np.array([0, 5, 5, 5]), 4, rng)
        assert quota[0] == 0 and quota.sum() == 4 and quota[1:].min() == 1
        extra += quota == 2
    # The one extra sample goes to each open cell with probability 1/3.
    assert np.abs(extra[1:] / trials - 1 / 3).max() < 5 * math.sqrt((1 / 3) * (2 / 3) / trials)
    with pytest.raises(NotEnoughPixelsError):
        allocate_quotas(np.array([1, 2]), 4, rng)


@pytest.mark.parametrize("normals_given", [True, False])
@pytest.mark.parametrize("k", [2, 3])
def test_weighted_stratified_draws_each_cell_by_reliability(k, normals_given, serial_numba):
    # K cells of a 2×3 plane whose cos θ spans 0.083–0.98 (exact, from the plane): one pixel
    # per cell, ∝ cos θ inside the cell. Uniform picks (or a lost weight) change the law
    # decisively: e.g. 0.75 against 0.5 for the better pixel of the last column. With the
    # normals given the cells are drawn from the whole map, without them by proposal.
    depth, intr, cosine = tilted_plane(2, 3)
    normals = estimate_normals(depth, intr) if normals_given else None
    row_edges, col_edges = stratified_grid(depth.shape, k)
    cells = cell_of(*np.divmod(np.arange(depth.size), 3), row_edges, col_edges)
    members = [np.flatnonzero(cells == c) for c in range(cells.max() + 1)]
    assert len(members) == k
    law = {
        tuple(sorted(pick)): math.prod(cosine.flat[i] / cosine.flat[m].sum() for i, m in zip(pick, members))
        for pick in itertools.product(*members)
    }
    rng = np.random.default_rng(5)
    draws = []
    for _ in range(1500):
        result = sample(
            depth, k, sampler="stratified:weight=geometry", intrinsics=intr, normals=normals, rng=rng
        )
        draws.append(tuple(sorted(result.rows * 3 + result.cols)))
    assert fit_p_value(draws, law) > 1e-3


def test_stratified_pick_max_takes_the_most_reliable_pixel_of_each_cell():
    depth, intr, _ = bumpy_scene(24, 32, 5, hole_fraction=0.0)
    k = 12
    result = sample(depth, k, sampler="stratified:weight=geometry,pick=max", intrinsics=intr, seed=3)
    row_edges, col_edges = stratified_grid(depth.shape, k)
    cells = cell_of(*np.divmod(np.arange(depth.size), depth.shape[1]), row_edges, col_edges).reshape(
        depth.shape
    )
    for r, c in zip(result.rows, result.cols, strict=True):
        assert result.weights[r, c] == result.weights[cells == cells[r, c]].max()


def test_stratified_rejects_bad_options():
    depth, intr, _ = bumpy_scene(12, 12, 6)
    with pytest.raises(ConfigError, match="weight=geometry"):
        sample(depth, 4, sampler="stratified:pick=max", seed=0)
    with pytest.raises(ConfigError, match="weight=geometry"):
        sample(depth, 4, sampler="stratified:beta=3", seed=0)
    with pytest.raises(ConfigError, match="weight"):
        sample(depth, 4, sampler="stratified:weight=curvy", intrinsics=intr, seed=0)


# ----------------------------------------------------------------------------- Poisson disk
def min_pair_distance(rows, cols) -> float:
    points = np.stack([rows, cols], axis=1).astype(np.float64)
    if len(points) < 2:
        return math.inf
    return min(math.dist(a, b) for a, b in itertools.combinations(points, 2))


@settings(max_examples=30, deadline=None)
@given(
    h=st.integers(5, 40),
    w=st.integers(5, 40),
    density=st.floats(0.2, 1.0),
    k_frac=st.floats(0.0, 0.6),
    seed=st.integers(0, 2**32 - 1),
    weighted=st.booleans(),
)
def test_poisson_disk_respects_its_minimum_distance(h, w, density, k_frac, seed, weighted):
    rng = np.random.default_rng(seed)
    valid = rng.random((h, w)) < density
    candidates = np.flatnonzero(valid)
    if candidates.size == 0:
        return
    k = max(1, int(k_frac * candidates.size))
    weights = np.where(valid, rng.random((h, w)) + 0.01 if weighted else 1.0, 0.0)
    flat, radius = poisson_disk_indices(weights, k, rng)
    assert flat.size == k and np.unique(flat).size == k and valid.ravel()[flat].all()
    rows, cols = np.divmod(flat, w)
    assert min_pair_distance(rows, cols) >= radius
    assert radius >= poisson_disk_radius_bound(candidates.size, k)


def test_poisson_disk_radius_bound_by_hand():
    # √(N/(πK)) − 1/√2, at least 1 px: N = 50, K = 1 gives 3.98942280 − 0.70710678.
    assert poisson_disk_radius_bound(50, 1) == pytest.approx(3.28231602, rel=1e-8)
    assert poisson_disk_radius_bound(400, 4) == pytest.approx(4.93478905, rel=1e-8)
    assert poisson_disk_radius_bound(10, 5) == 1.0


def test_poisson_disk_sampler_spreads_points_further_than_uniform():
    depth, intr, _ = bumpy_scene(48, 64, 7)
    n, k = int(np.count_nonzero(depth)), 40
    blue = sample(depth, k, sampler="poisson-disk", seed=0)
    white = sample(depth, k, sampler="uniform", seed=0)
    assert min_pair_distance(blue.rows, blue.cols) >= poisson_disk_radius_bound(n, k)
    assert min_pair_distance(blue.rows, blue.cols) > min_pair_distance(white.rows, white.cols)


def test_poisson_disk_fixed_distance():
    depth = np.ones((20, 20), dtype=np.float32)
    result = sample(depth, 10, sampler="poisson-disk:min_distance=4", seed=1)
    assert result.k == 10 and min_pair_distance(result.rows, result.cols) >= 4
    with pytest.raises(NotEnoughPixelsError, match="min_distance"):
        sample(depth, 10, sampler="poisson-disk:min_distance=15", seed=1)
    few = sample(depth, 10, sampler="poisson-disk:min_distance=15", seed=1, allow_fewer=True)
    assert 1 <= few.k < 10 and min_pair_distance(few.rows, few.cols) >= 15
    with pytest.raises(ConfigError, match="min_distance"):
        sample(depth, 10, sampler="poisson-disk:min_distance=0.5", seed=1)


def test_weighted_poisson_disk_prefers_reliable_pixels():
    # A random reliability field: weighted draws put the samples on pixels about twice as
    # reliable as unweighted ones (the field's mean is 0.25), with the same spacing.
    h, w, k = 30, 60, 60
    weights = np.random.default_rng(5).random((h, w)) ** 3 + 0.01
    weighted = [poisson_disk_indices(weights, k, np.random.default_rng(s)) for s in range(40)]
    plain = [poisson_disk_indices(np.ones((h, w)), k, np.random.default_rng(s)) for s in range(40)]
    weighted_mean = np.mean([weights.flat[flat].mean() for flat, _ in weighted])
    plain_mean = np.mean([weights.flat[flat].mean() for flat, _ in plain])
    assert plain_mean == pytest.approx(weights.mean(), abs=0.02)
    assert weighted_mean > 1.8 * plain_mean
    assert np.mean([r for _, r in weighted]) == pytest.approx(np.mean([r for _, r in plain]), rel=0.05)


def dart_throwing(order, k: int, radius: float, width: int) -> tuple[int, ...]:
    """The first ≤ k pixels of a visiting order that lie ≥ radius from every earlier accepted one."""
    accepted: list[int] = []
    for i in order:
        if all(math.dist(divmod(i, width), divmod(j, width)) >= radius for j in accepted):
            accepted.append(i)
            if len(accepted) == k:
                break
    return tuple(accepted)


@pytest.mark.parametrize(
    ("weight", "normals_given"), [("uniform", True), ("geometry", True), ("geometry", False)]
)
def test_poisson_disk_at_a_fixed_distance_follows_its_visiting_order(weight, normals_given, serial_numba):
    # On a 2×3 plane (cos θ 0.083–0.98, exact) with r = 2, the accepted pixels are those of dart
    # throwing in a visiting order of successive draws ∝ weight; the exact law enumerates all
    # 720 orders. A middle-column pixel has no partner 2 px away, so some draws give 1 pixel.
    # Without the normals the weighted draws score pixels as they are drawn (by proposal).
    depth, intr, cosine = tilted_plane(2, 3)
    normals = estimate_normals(depth, intr) if normals_given else None
    weights = cosine if weight == "geometry" else np.ones_like(cosine)
    law = law_of(lambda order: dart_throwing(order, 2, 2.0, 3), weights)
    spec = f"poisson-disk:weight={weight},min_distance=2"
    rng = np.random.default_rng(3)
    draws = []
    for _ in range(3000):
        result = sample(depth, 2, sampler=spec, intrinsics=intr, normals=normals, rng=rng, allow_fewer=True)
        draws.append(tuple(result.rows * 3 + result.cols))
    assert fit_p_value(draws, law) > 1e-3


def test_weighted_poisson_disk_takes_its_first_pixel_by_reliability(serial_numba):
    depth, intr, cosine = tilted_plane(2, 3)
    normals = estimate_normals(depth, intr)
    rng = np.random.default_rng(4)
    draws = []
    for _ in range(3000):
        result = sample(
            depth, 1, sampler="poisson-disk:weight=geometry", intrinsics=intr, normals=normals, rng=rng
        )
        draws.append(tuple(result.rows * 3 + result.cols))
    assert fit_p_value(draws, successive_draw_law(cosine, 1)) > 1e-3


def dyadic_weights(h: int, w: int, seed: int, hole_fraction: float, uniform: bool) -> np.ndarray:
    """Weights k/8 (exact sums) with holes; 0/1 uint8 for ``uniform``."""
    rng = np.random.default_rng(seed)
    present = rng.random((h, w)) >= hole_fraction
    if uniform:
        return present.astype(np.uint8)
    return (rng.integers(1, 9, (h, w)) / 8 * present).astype(np.float32)


@settings(max_examples=40, deadline=None)
@given(
    h=st.integers(3, 30),
    w=st.integers(3, 30),
    hole_fraction=st.floats(0, 0.6),
    k_frac=st.floats(0, 0.4),
    seed=st.integers(0, 2**32 - 1),
    uniform=st.booleans(),
    fixed=st.booleans(),
)
def test_poisson_disk_matches_the_slow_reference_on_the_same_uniforms(
    h, w, hole_fraction, k_frac, seed, uniform, fixed
):
    # The kernel (urn, cover loops, reopening, radius schedule) against a plain re-statement:
    # each accepted pixel drawn ∝ weight among the candidates ≥ r from all accepted, r shrunk
    # by the documented rule when none is left. Exact sums: they agree pixel for pixel.
    weights = dyadic_weights(h, w, seed, hole_fraction, uniform)
    n = int(np.count_nonzero(weights))
    if n == 0:
        return
    k = max(1, int(k_frac * n))
    if fixed:
        r2, floor2, min_distance = 2.5**2, 2.5**2, 2.5
    else:
        r2, floor2, min_distance = (
            poisson_disk_start_radius((h, w), n, k) ** 2,
            poisson_disk_radius_bound(n, k) ** 2,
            None,
        )
    flat, radius = poisson_disk_indices(weights, k, np.random.default_rng(seed), min_distance)
    expected, expected_r2 = reference_samplers.dart_throwing(
        weights, k, r2, floor2, not fixed, np.random.default_rng(seed)
    )
    np.testing.assert_array_equal(flat, expected)
    if k > 1 or fixed:
        assert radius == pytest.approx(math.sqrt(expected_r2), rel=1e-12)


@pytest.mark.parametrize(("h", "w", "k"), [(2, 3, 3), (3, 4, 4), (3, 5, 4)])
def test_poisson_disk_relaxation_follows_its_exact_law(h, w, k):
    # The law of (sample set, final radius) on tiny images mixes maximal sets of K pixels at
    # the start radius with sets that needed one or two shrinks (3×4: three final radii);
    # reference_samplers.relaxation_law enumerates it from the documented process. Weights:
    # the exact cos θ of a tilted plane on 2×3 (0.083–0.98), levels 0.2–1 elsewhere.
    weights = tilted_plane(h, w)[2] if (h, w) == (2, 3) else (1 + np.arange(h * w) % 5).reshape(h, w) / 5
    n = h * w
    law = reference_samplers.relaxation_law(
        weights, k, poisson_disk_start_radius((h, w), n, k) ** 2, poisson_disk_radius_bound(n, k) ** 2
    )
    assert len({r2 for _, r2 in law}) >= 2, "the law must mix several final radii"
    law = {(flat, round(r2, 9)): p for (flat, r2), p in law.items()}
    rng = np.random.default_rng(13)
    draws = []
    for _ in range(4000):
        flat, radius = poisson_disk_indices(weights, k, rng)
        draws.append((tuple(sorted(flat)), round(radius**2, 9)))
    assert fit_p_value(draws, law) > 1e-3


@settings(max_examples=40, deadline=None)
@given(
    h=st.integers(2, 40),
    w=st.integers(2, 40),
    hole_fraction=st.floats(0, 0.7),
    k_frac=st.floats(0, 0.5),
    seed=st.integers(0, 2**32 - 1),
    uniform=st.booleans(),
    pick_max=st.booleans(),
)
def test_stratified_matches_the_slow_reference_on_the_same_uniforms(
    h, w, hole_fraction, k_frac, seed, uniform, pick_max
):
    weights = dyadic_weights(h, w, seed, hole_fraction, uniform)
    n = int(np.count_nonzero(weights))
    if n == 0:
        return
    k = max(1, int(k_frac * n))
    drawn = stratified_indices(weights, k, np.random.default_rng(seed), "max" if pick_max else "random")
    expected = reference_samplers.stratified(weights, k, np.random.default_rng(seed), pick_max)
    np.testing.assert_array_equal(drawn, expected)


# ----------------------------------------------------------------------------- stereo
def test_sobel_gradient_of_a_ramp():
    h, w, slope = 9, 12, 3.0
    grey = np.tile(np.arange(w) * slope, (h, 1))
    rgb = np.repeat(grey[..., None], 3, axis=2).astype(np.uint8)
    magnitude = grey_gradient_magnitude(rgb, blur=0)
    # Sobel = smoothing [1, 2, 1] across × central difference along: gain 4 · 2 · slope.
    np.testing.assert_allclose(magnitude[:, 1:-1], 8 * slope, rtol=1e-6)


def sobel_of_a_profile_by_hand(profile, sigma: float) -> np.ndarray:
    """|Sobel| along the profile of an image that varies along one axis only: the profile
    blurred by the sampled Gaussian exp(−j²/2σ²), |j| ≤ ⌊4σ + ½⌋ (normalised), with the edge
    values repeated beyond the ends, then the central difference times 4, the gain of the
    [1, 2, 1] smoothing across a constant axis."""
    p = np.asarray(profile, dtype=np.float64)
    ends = np.arange(p.size)
    if sigma > 0:
        radius = int(4 * sigma + 0.5)
        taps = np.exp(-(np.arange(-radius, radius + 1) ** 2) / (2 * sigma**2))
        taps /= taps.sum()
        p = np.array(
            [
                sum(t * p[min(max(c - j, 0), p.size - 1)] for t, j in zip(taps, range(-radius, radius + 1)))
                for c in ends
            ]
        )
    return np.abs(4 * (p[np.minimum(ends + 1, p.size - 1)] - p[np.maximum(ends - 1, 0)]))


@pytest.mark.parametrize("blur", [None, 0.0, 0.6, 2.0])
@pytest.mark.parametrize("axis", [0, 1])
def test_gradient_magnitude_of_a_one_dimensional_profile_by_hand(blur, axis):
    # A random grey profile along one axis, the same along the other: the blur (default σ = 1),
    # the repeated edge at the borders and the Sobel gain follow from the definitions.
    profile = np.random.default_rng(13).integers(0, 256, 23)
    expected = sobel_of_a_profile_by_hand(profile, 1.0 if blur is None else blur)
    grey = np.tile(profile, (9, 1)) if axis == 1 else np.tile(profile[:, None], (1, 9))
    rgb = np.repeat(grey[..., None], 3, axis=2).astype(np.uint8)
    magnitude = grey_gradient_magnitude(rgb) if blur is None else grey_gradient_magnitude(rgb, blur)
    assert magnitude.dtype == np.float32 and magnitude.shape == grey.shape
    expected = np.tile(expected, (9, 1)) if axis == 1 else np.tile(expected[:, None], (1, 9))
    np.testing.assert_allclose(magnitude, expected, rtol=1e-6, atol=1e-4)
    with pytest.raises(ConfigError, match=r"^blur must be a finite number >= 0, got -1"):
        grey_gradient_magnitude(rgb, -1)


@pytest.mark.parametrize("blur", [None, 0.0, 2.5])
def test_stereo_takes_the_k_strongest_of_distinct_gradients_strongest_first(blur):
    # A random image: all gradients differ, so the K strongest valid pixels and their order are
    # unique (ties, as in the test above, would hide a partial or ascending sort or a lost σ).
    depth, _, rgb = bumpy_scene(16, 20, 12)
    valid = depth > 0
    sigma = 1.0 if blur is None else blur
    magnitude = grey_gradient_magnitude(rgb, sigma)
    assert np.unique(magnitude[valid]).size == np.count_nonzero(valid)
    k = 30
    flat = np.flatnonzero(valid)
    expected = flat[np.argsort(-magnitude.ravel()[flat])[:k]]
    other_sigma = flat[np.argsort(-grey_gradient_magnitude(rgb, sigma + 1).ravel()[flat])[:k]]
    assert set(other_sigma) != set(expected), "σ must matter on this image"
    spec = "stereo" if blur is None else f"stereo:blur={blur}"
    result = sample(depth, k, sampler=spec, seed=0, rgb=rgb)
    np.testing.assert_array_equal(result.rows * 20 + result.cols, expected)
    # the weights shown are the gradient over its maximum, on valid pixels
    assert result.weights.dtype == np.float32
    np.testing.assert_array_equal(result.weights, np.where(valid, magnitude / magnitude.max(), 0))
    # no texture: all weights 0; one grey level of texture (peak gradient < 1): still peak 1
    flat_image = np.full_like(rgb, 77)
    assert (sample(depth, k, sampler="stereo", seed=0, rgb=flat_image).weights == 0).all()
    flat_image[8, 10] += 1
    faint = sample(depth, k, sampler="stereo", seed=0, rgb=flat_image).weights
    assert grey_gradient_magnitude(flat_image).max() < 1 and faint.max() == 1


def test_stereo_takes_the_strongest_gradients_and_needs_rgb():
    depth, intr, _ = bumpy_scene(20, 30, 8)
    rgb = np.zeros((20, 30, 3), dtype=np.uint8)
    rgb[:, 15:] = 200
    rgb[10:, :5] = 90
    k = 25
    result = sample(depth, k, sampler="stereo", seed=0, rgb=rgb)
    magnitude = grey_gradient_magnitude(rgb, 1.0)
    chosen = magnitude[result.rows, result.cols]
    others = magnitude[(depth > 0) & ~result.mask]
    assert result.k == k and chosen.min() >= others.max()
    assert (np.diff(chosen) <= 0).all()  # strongest first
    with pytest.raises(ConfigError, match="colour image"):
        sample(depth, k, sampler="stereo", seed=0)


def test_stereo_breaks_ties_at_random():
    depth = np.ones((10, 10), dtype=np.float32)
    flat = np.full((10, 10, 3), 128, dtype=np.uint8)
    draws = {tuple(sample(depth, 5, sampler="stereo", seed=s, rgb=flat).mask.ravel()) for s in range(5)}
    assert len(draws) > 1


# ----------------------------------------------------------------------------- mixture
@pytest.mark.parametrize("lam", [None, 0.0, 0.5, 1.0])
def test_mixture_draws_by_the_mixed_law(lam, serial_numba):
    # A 2×3 plane with one hole: 5 valid pixels whose exact cos θ spans 0.083–0.98. The ordered
    # pairs follow successive draws ∝ (1 − λ)/N + λ·cos θ/Σ cos θ (λ = 0.5 by default), so
    # drawing uniformly, or by reliability alone, fails at λ = 0.5.
    depth, intr, cosine = tilted_plane(2, 3)
    depth[1, 1] = 0
    cosine[1, 1] = 0
    normals = estimate_normals(depth, intr)
    share = 0.5 if lam is None else lam
    valid = depth > 0
    mixed = np.where(valid, (1 - share) / valid.sum() + share * cosine / cosine.sum(), 0.0)
    spec = "mixture" if lam is None else f"mixture:lam={lam}"
    rng = np.random.default_rng(8)
    draws = []
    for _ in range(3000):
        result = sample(depth, 2, sampler=spec, intrinsics=intr, normals=normals, rng=rng)
        draws.append(tuple(result.rows * 3 + result.cols))
    assert fit_p_value(draws, successive_draw_law(mixed, 2)) > 1e-3


def test_mixture_weights_formula():
    valid = np.array([[True, True], [False, True]])
    score = np.array([[0.5, 0.0], [0.0, 1.5]])
    lam = 0.25
    expected = np.array([[0.75 / 3 + 0.25 * 0.25, 0.75 / 3], [0.0, 0.75 / 3 + 0.25 * 0.75]])
    weights = mixture_weights(valid, score, lam)
    np.testing.assert_allclose(weights, expected)
    assert weights.sum() == pytest.approx(1.0)
    with pytest.raises(ConfigError, match="lam"):
        mixture_weights(valid, score, 1.5)


def test_mixture_without_intrinsics_only_at_lambda_0():
    depth, _, _ = bumpy_scene(10, 10, 10)
    assert sample(depth, 5, sampler="mixture:lam=0", seed=0).k == 5
    with pytest.raises(ConfigError, match="intrinsics"):
        sample(depth, 5, sampler="mixture:lam=0.5", seed=0)


# ----------------------------------------------------------------------------- coverage
def test_coverage_distance_against_brute_force():
    rng = np.random.default_rng(11)
    valid = rng.random((9, 13)) < 0.7
    rows, cols = np.array([0, 4, 8]), np.array([2, 7, 12])
    brute = [
        min(math.hypot(r - sr, c - sc) for sr, sc in zip(rows, cols, strict=True))
        for r, c in zip(*np.nonzero(valid), strict=True)
    ]
    assert coverage_distance(valid, rows, cols) == pytest.approx(np.mean(brute))
    with pytest.raises(ConfigError):
        coverage_distance(valid, [], [])


@pytest.mark.parametrize("spec", EXACT_SAMPLERS + ["bernoulli"])
def test_no_valid_pixel_raises_or_gives_an_empty_sample(spec):
    depth = np.zeros((8, 9), dtype=np.float32)
    rgb = np.zeros((8, 9, 3), dtype=np.uint8)
    intr = Intrinsics(fx=9, fy=9, cx=4, cy=4)
    with pytest.raises(NotEnoughPixelsError):
        sample(depth, 3, sampler=spec, intrinsics=intr, rgb=rgb, seed=0)
    assert sample(depth, 3, sampler=spec, intrinsics=intr, rgb=rgb, seed=0, allow_fewer=True).k == 0
