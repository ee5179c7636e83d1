"""The sampler contract, and the geometry sampler's distribution against exact probabilities."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

import geosparse as gs
from geosparse.errors import ConfigError, InvalidDepthError, NotEnoughPixelsError, UnknownNameError
from geosparse.geometry import DEFAULT_BETA
from geosparse.samplers.draws import weighted_order, weighted_without_replacement

from . import reference_samplers
from .conftest import render_sphere, small_intrinsics
from .exact_laws import fit_p_value, successive_draw_law, tilted_plane

INTR = small_intrinsics(24, 18, f=22.0)


def scene(seed: int, holes: float) -> np.ndarray:
    depth, _, _ = render_sphere(INTR, 18, 24, centre=(0.1, 0.0, 2.0), radius=0.9)
    rng = np.random.default_rng(seed)
    depth = depth * (1 + 0.01 * rng.standard_normal(depth.shape)).astype(np.float32)
    depth[rng.random(depth.shape) < holes] = 0
    return depth


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    holes=st.floats(0, 0.5),
    k=st.integers(1, 60),
    sampler=st.sampled_from(["uniform", "geometry", "geometry:beta=5", "geometry:radius=0.3"]),
)
def test_contract(seed, holes, k, sampler):
    depth = scene(seed % 1000, holes)
    try:
        s = gs.sample(depth, k, sampler=sampler, intrinsics=INTR, seed=seed)
    except NotEnoughPixelsError:
        drawable = (depth > 0) if sampler == "uniform" else gs.reliability(depth, INTR) > 0
        assert k > drawable.sum() or "radius" in sampler
        return
    assert s.k == k == len(s.rows) == len(s.cols)
    flat = s.rows * depth.shape[1] + s.cols
    assert len(np.unique(flat)) == k, "pixels must be distinct"
    assert (depth[s.rows, s.cols] > 0).all(), "only valid pixels"
    np.testing.assert_array_equal(s.values, depth[s.rows, s.cols])
    assert np.count_nonzero(s.depth) == k and s.depth.dtype == np.float32
    if s.weights is not None:
        assert (s.weights[s.rows, s.cols] > 0).all(), "zero reliability is never drawn"
    again = gs.sample(depth, k, sampler=sampler, intrinsics=INTR, seed=seed)
    np.testing.assert_array_equal(again.rows, s.rows)
    np.testing.assert_array_equal(again.cols, s.cols)


@pytest.mark.parametrize("sampler", ["uniform", "geometry"])
def test_different_seeds_differ(sampler):
    depth = scene(0, 0.1)
    a = gs.sample(depth, 50, sampler=sampler, intrinsics=INTR, seed=1)
    b = gs.sample(depth, 50, sampler=sampler, intrinsics=INTR, seed=2)
    assert set(zip(a.rows, a.cols)) != set(zip(b.rows, b.cols))


def test_rng_and_seed_agree():
    depth = scene(0, 0.1)
    a = gs.sample(depth, 30, intrinsics=INTR, seed=5)
    b = gs.sample(depth, 30, intrinsics=INTR, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a.depth, b.depth)


# ----------------------------------------------------------------------------- weighted draws
def test_weighted_order_is_the_order_of_successive_draws():
    # The whole order, against the exact law of all 120 orders of the 5 positive weights: keys
    # U/w instead of E/w, a descending sort or a lost weight all change it decisively.
    weights = np.array([1.0, 2.0, 0.0, 4.0, 8.0, 3.0], dtype=np.float32)
    rng = np.random.default_rng(2024)
    orders = [tuple(weighted_order(weights, rng)) for _ in range(20000)]
    assert fit_p_value(orders, successive_draw_law(weights, 5)) > 1e-3


@settings(max_examples=60, deadline=None)
@given(
    weights=st.lists(
        st.sampled_from([0.0, 1e-3, 0.5, 1.0, 7.0]) | st.floats(0, 100), min_size=1, max_size=300
    ),
    k_fraction=st.floats(0, 1),
    seed=st.integers(0, 2**32 - 1),
)
def test_weighted_without_replacement_is_the_start_of_the_order(weights, k_fraction, seed):
    # The k first draws, in draw order, also for k = all positive weights and k beyond them.
    weights = np.array(weights, dtype=np.float32)
    order = weighted_order(weights, np.random.default_rng(seed))
    np.testing.assert_array_equal(np.sort(order), np.flatnonzero(weights > 0))
    for k in {1, max(1, round(k_fraction * order.size)), order.size, order.size + 1} - {0}:
        if k > order.size:
            with pytest.raises(NotEnoughPixelsError):
                weighted_without_replacement(weights, k, np.random.default_rng(seed))
        else:
            drawn = weighted_without_replacement(weights, k, np.random.default_rng(seed))
            np.testing.assert_array_equal(drawn, order[:k])


@settings(max_examples=40, deadline=None)
@given(
    size=st.sampled_from([1, 5, 63, 64, 65, 700, 4096, 4097, 9000]),
    zero_fraction=st.floats(0, 0.9),
    k_fraction=st.floats(0, 1),
    seed=st.integers(0, 2**32 - 1),
    dtype=st.sampled_from([np.float32, np.float64]),
)
def test_weighted_draws_match_the_slow_reference_on_the_same_uniforms(
    size, zero_fraction, k_fraction, seed, dtype
):
    # Sizes around the urn's block (64) and group (4096) edges. Dyadic weights make every sum
    # exact, so the urn (three levels of partial sums, blocks recomputed as draws empty them)
    # must pick exactly the index of a plain cumulative sum over the weights still left.
    rng = np.random.default_rng(seed)
    weights = (rng.integers(1, 64, size) / 8 * (rng.random(size) >= zero_fraction)).astype(dtype)
    positive = int(np.count_nonzero(weights))
    if positive == 0:
        return
    k = max(1, min(positive, round(k_fraction * positive), 300))
    drawn = weighted_without_replacement(weights, k, np.random.default_rng(seed + 1))
    expected = reference_samplers.successive_draws(weights, k, np.random.default_rng(seed + 1))
    np.testing.assert_array_equal(drawn, expected)


@pytest.mark.parametrize("beta", [None, 3.0])
def test_geometry_sampler_draws_successively_by_cos_beta_of_the_geometry(beta):
    # 6 pixels of a plane whose exact cos θ spans 0.083–0.98: the ordered pairs drawn follow
    # successive draws ∝ cos^β θ, computed from the plane, not from the code.
    depth, intr, cosine = tilted_plane(2, 3)
    normals = gs.estimate_normals(depth, intr)
    spec = "geometry" if beta is None else f"geometry:beta={beta}"
    law = successive_draw_law(cosine ** (DEFAULT_BETA if beta is None else beta), 2)
    rng = np.random.default_rng(11)
    draws = []
    for _ in range(3000):
        s = gs.sample(depth, 2, sampler=spec, intrinsics=intr, normals=normals, rng=rng)
        draws.append(tuple(s.rows * 3 + s.cols))
    assert fit_p_value(draws, law) > 1e-3


def test_uniform_is_uniform():
    depth = np.ones((6, 6), np.float32)
    depth[0, 0] = 0
    rng = np.random.default_rng(3)
    counts = np.zeros(36)
    for _ in range(6000):
        s = gs.sample(depth, 4, sampler="uniform", rng=rng)
        counts[s.rows * 6 + s.cols] += 1
    assert counts[0] == 0
    assert stats.chisquare(counts[1:]).pvalue > 1e-3


def test_k_too_large_and_allow_fewer():
    depth = np.zeros((10, 10), np.float32)
    depth[2:5, 2:5] = 1.0
    with pytest.raises(NotEnoughPixelsError, match="only 9"):
        gs.sample(depth, 10, sampler="uniform", seed=0)
    s = gs.sample(depth, 10, sampler="uniform", seed=0, allow_fewer=True)
    assert s.k == 9


def test_bad_requests():
    depth = np.ones((10, 10), np.float32)
    for k in (0, -3, 2.5, True):
        with pytest.raises(ConfigError):
            gs.sample(depth, k, sampler="uniform")
    with pytest.raises(UnknownNameError):
        gs.sample(depth, 3, sampler="nope")
    with pytest.raises(ConfigError):
        gs.sample(depth, 3, sampler="uniform:beta=2")
    with pytest.raises(ConfigError):
        gs.sample(depth, 3, sampler="geometry")  # no intrinsics
    with pytest.raises(ConfigError):
        gs.sample(depth, 3, sampler="uniform", seed=1, rng=np.random.default_rng(1))
    bad = depth.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InvalidDepthError):
        gs.sample(bad, 3, sampler="uniform")
    s = gs.sample(bad, 99, sampler="uniform", allow_nonfinite=True, seed=0)
    assert (s.rows * 10 + s.cols != 0).all()
    with pytest.raises(gs.ShapeMismatchError):
        gs.sample(depth, 3, sampler="uniform", rgb=np.zeros((9, 10, 3), np.uint8))


def test_precomputed_normals_are_used_only_for_their_own_neighbourhood():
    depth = scene(0, 0.1)
    wide = gs.estimate_normals(depth, INTR, window=7)
    # Matching options: the given normals are used, no intrinsics needed.
    s = gs.sample(depth, 20, sampler="geometry:window=7", normals=wide, seed=3)
    np.testing.assert_array_equal(s.weights, gs.reliability(wide))
    # Other options: the request estimates its own, or says why it cannot.
    s = gs.sample(depth, 20, sampler="geometry", normals=wide, intrinsics=INTR, seed=3)
    np.testing.assert_array_equal(s.weights, gs.reliability(depth, INTR))
    with pytest.raises(ConfigError, match="estimated with NormalOptions\\(window=7"):
        gs.sample(depth, 20, sampler="geometry", normals=wide, seed=3)


def test_registry_accepts_new_samplers():
    @gs.register_sampler("test-first-k")
    def _first(request, rng):
        return np.flatnonzero(request.valid)[: request.k], None

    s = gs.sample(np.ones((4, 4), np.float32), 3, sampler="test-first-k")
    assert list(s.cols) == [0, 1, 2] and "test-first-k" in gs.available_samplers()
