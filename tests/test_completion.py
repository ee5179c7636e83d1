"""Completion backends: sparse values kept, planes recovered, colour edges followed."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geosparse.completion import available_backends, complete, get_backend
from geosparse.errors import ConfigError, InvalidDepthError

CPU_BACKENDS = ("nearest", "linear", "colorization")


def _random_sparse(rng, h=24, w=32, n=12):
    sparse = np.zeros((h, w), dtype=np.float32)
    flat = rng.choice(h * w, size=n, replace=False)
    sparse.ravel()[flat] = rng.uniform(0.5, 5.0, size=n).astype(np.float32)
    rgb = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
    return rgb, sparse


def test_backends_are_registered():
    assert set(CPU_BACKENDS) <= set(available_backends())


@pytest.mark.parametrize("name", CPU_BACKENDS)
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 30))
def test_sparse_values_are_kept_and_output_stays_in_their_range(name, seed, n):
    rgb, sparse = _random_sparse(np.random.default_rng(seed), n=n)
    dense = get_backend(name).complete(rgb, sparse)
    known = sparse > 0
    assert dense.shape == sparse.shape and dense.dtype == np.float32
    np.testing.assert_allclose(dense[known], sparse[known], rtol=1e-5)
    # All three are convex combinations of the sparse values (maximum principle).
    lo, hi = sparse[known].min(), sparse[known].max()
    assert np.all(dense >= lo - 1e-4) and np.all(dense <= hi + 1e-4)


def test_linear_recovers_a_plane_inside_the_hull():
    h, w = 40, 50
    rows, cols = np.mgrid[0:h, 0:w]
    plane = (1.0 + 0.02 * rows + 0.03 * cols).astype(np.float32)
    sparse = np.zeros_like(plane)
    corners = [(0, 0), (0, w - 1), (h - 1, 0), (h - 1, w - 1), (17, 23), (30, 8)]
    for r, c in corners:
        sparse[r, c] = plane[r, c]
    dense = get_backend("linear").complete(np.zeros((h, w, 3), np.uint8), sparse)
    np.testing.assert_allclose(dense, plane, atol=1e-5)


def test_linear_falls_back_to_nearest_for_collinear_points():
    sparse = np.zeros((10, 12), dtype=np.float32)
    sparse[5, 2], sparse[5, 6], sparse[5, 10] = 1.0, 2.0, 3.0
    rgb = np.zeros((10, 12, 3), np.uint8)
    np.testing.assert_array_equal(
        get_backend("linear").complete(rgb, sparse), get_backend("nearest").complete(rgb, sparse)
    )


def _two_regions(h=32, w=48, edge=30):
    """Dark left part and bright right part; one sparse point in each, far from the edge."""
    rgb = np.full((h, w, 3), 30, np.uint8)
    rgb[:, edge:] = 220
    sparse = np.zeros((h, w), np.float32)
    sparse[h // 2, 3] = 1.0  # dark region
    sparse[h // 2, w - 3] = 3.0  # bright region
    return rgb, sparse, edge


def test_colorization_follows_colour_edges():
    rgb, sparse, edge = _two_regions()
    dense = get_backend("colorization").complete(rgb, sparse)
    assert np.abs(dense[:, : edge - 1] - 1.0).max() < 0.05
    assert np.abs(dense[:, edge + 1 :] - 3.0).max() < 0.05
    # The nearest point splits at the midpoint (column 24), not at the colour edge (30).
    nearest = get_backend("nearest").complete(rgb, sparse)
    assert np.abs(nearest[:, 26 : edge - 1] - 3.0).max() < 1e-6


def test_colorization_iterative_solver_agrees_with_direct():
    rgb, sparse = _random_sparse(np.random.default_rng(3), h=20, w=28, n=10)
    direct = get_backend("colorization:solver=direct").complete(rgb, sparse)
    iterative = get_backend("colorization:solver=bicgstab,tol=1e-10").complete(rgb, sparse)
    np.testing.assert_allclose(iterative, direct, atol=1e-4)


def test_backend_options_and_inputs_are_checked():
    with pytest.raises(ConfigError):
        get_backend("colorization:solver=magic")
    with pytest.raises(ConfigError):
        get_backend("linear:beta=2")
    with pytest.raises(InvalidDepthError):
        complete(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.float32), backend="linear")
