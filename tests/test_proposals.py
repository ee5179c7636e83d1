"""The geometry sampler's draws by rejection from uniform proposals (normals only where
proposed), against the whole-image normals and the exact successive-draw law."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import geosparse as gs
from geosparse.errors import NotEnoughPixelsError
from geosparse.normals_at import view_cosine_at
from geosparse.reliability import DEFAULT_BETA
from geosparse.samplers.spatial import cell_of, stratified_grid

from .conftest import render_sphere, small_intrinsics
from .exact_laws import fit_p_value, successive_draw_law, tilted_plane


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.sampled_from([(1, 1), (2, 3), (5, 130), (18, 24), (31, 7)]),
    holes=st.floats(0, 0.6),
    window=st.sampled_from([3, 5, 7]),
    min_points=st.sampled_from([3, 5, 9]),
)
def test_cosine_at_a_pixel_is_the_whole_image_estimate(seed, shape, holes, window, min_points):
    # Every pixel asked for, in a shuffled order with repeats, across chunk tails (130 > 128),
    # image borders, holes of 0, NaN and inf: the same validity and cosine as the whole map.
    h, w = shape
    intr = small_intrinsics(w, h, f=0.9 * max(h, w))
    depth, _, _ = render_sphere(intr, h, w, centre=(0.05, -0.02, 1.6), radius=0.7)
    rng = np.random.default_rng(seed)
    depth = depth * (1 + 0.02 * rng.standard_normal(depth.shape)).astype(np.float32)
    depth[rng.random(depth.shape) < holes] = rng.choice([0.0, np.nan, np.inf])
    if max(h, w) * 2 - 1 < window:
        return
    full = gs.estimate_normals(depth, intr, window=window, min_points=min_points)
    pixels = rng.permutation(np.concatenate([np.arange(depth.size), rng.integers(0, depth.size, 7)]))
    cosine = view_cosine_at(depth, intr, pixels, window=window, min_points=min_points)
    np.testing.assert_array_equal(cosine > 0, full.valid.ravel()[pixels])
    np.testing.assert_allclose(cosine, full.view_cosine().ravel()[pixels], rtol=0, atol=2e-6)


def test_cosine_at_rejects_pixels_outside_the_image():
    depth, intr, _ = tilted_plane(2, 3)
    with pytest.raises(gs.GeosparseError, match="must lie in"):
        view_cosine_at(depth, intr, [6])


def embedded_plane(height: int = 30, width: int = 30, at: tuple[int, int] = (12, 9)):
    """The 2×3 tilted plane of :func:`tilted_plane` (cos θ 0.083–0.98, known exactly) at rows
    ``at[0]``…, columns ``at[1]``… of an otherwise empty frame, seen through the same rays."""
    patch, intr, cosine = tilted_plane(2, 3)
    depth = np.zeros((height, width), np.float32)
    depth[at[0] : at[0] + 2, at[1] : at[1] + 3] = patch
    intr = gs.Intrinsics(fx=intr.fx, fy=intr.fy, cx=intr.cx + at[1], cy=intr.cy + at[0])
    flat = ((np.arange(2)[:, None] + at[0]) * width + np.arange(3)[None, :] + at[1]).ravel()
    return depth, intr, cosine.ravel(), flat


@pytest.mark.parametrize("beta", [None, 3.0])
def test_draws_by_proposal_follow_successive_draws_by_cos_beta(beta):
    # The plane fills the frame: every sample is drawn by rejection (no normal map), and the
    # ordered pairs follow successive draws ∝ the plane's exact cos^β θ.
    depth, intr, cosine = tilted_plane(2, 3)
    spec = "geometry" if beta is None else f"geometry:beta={beta}"
    law = successive_draw_law(cosine ** (DEFAULT_BETA if beta is None else beta), 2)
    rng = np.random.default_rng(5)
    draws, by_proposal = [], 0
    for _ in range(3000):
        s = gs.sample(depth, 2, sampler=spec, intrinsics=intr, rng=rng)
        by_proposal += callable(s._weights)
        draws.append(tuple(s.rows * 3 + s.cols))
    assert by_proposal == 3000
    assert fit_p_value(draws, law) > 1e-3


def test_draws_that_run_out_of_proposals_go_on_with_the_same_law():
    # 6 drawable pixels of 900: within its budget of proposals the rejection accepts 0, 1 or 2
    # of them, and the whole map and the urn draw the rest. The mixture must still be exactly
    # successive draws ∝ cos θ, with both ways of finishing taken often.
    depth, intr, cosine, flat = embedded_plane()
    law = {tuple(flat[list(order)]): p for order, p in successive_draw_law(cosine, 2).items()}
    rng = np.random.default_rng(8)
    draws, by_proposal = [], 0
    for _ in range(3000):
        s = gs.sample(depth, 2, intrinsics=intr, rng=rng)
        by_proposal += callable(s._weights)
        draws.append(tuple(s.rows * depth.shape[1] + s.cols))
    assert 300 < by_proposal < 2700
    assert fit_p_value(draws, law) > 1e-3


def test_too_few_reliable_pixels_raise_or_are_all_taken():
    depth, intr, _, flat = embedded_plane()
    with pytest.raises(NotEnoughPixelsError, match="only 6 pixels with a positive reliability"):
        gs.sample(depth, 7, intrinsics=intr, seed=0)
    s = gs.sample(depth, 7, intrinsics=intr, seed=0, allow_fewer=True)
    assert sorted(s.rows * depth.shape[1] + s.cols) == sorted(flat)


def test_the_weights_of_a_sample_by_proposal_are_the_whole_map_when_read():
    intr = small_intrinsics(40, 30, f=35.0)
    depth, _, _ = render_sphere(intr, 30, 40, centre=(0.1, 0.0, 2.0), radius=0.9)
    s = gs.sample(depth, 50, sampler="geometry:beta=2", intrinsics=intr, seed=4)
    again = gs.sample(depth, 50, sampler="geometry:beta=2", intrinsics=intr, seed=4)
    np.testing.assert_array_equal(s.rows, again.rows)
    np.testing.assert_array_equal(s.cols, again.cols)
    assert callable(s._weights)
    np.testing.assert_array_equal(s.weights, gs.reliability(depth, intr, beta=2))
    assert (s.weights[s.rows, s.cols] > 0).all()


@pytest.mark.parametrize("spec", ["geometry:radius=0.3", "geometry:curvature=0.05", "geometry:window=7"])
def test_reliability_that_needs_the_whole_map_or_normals_given_use_the_map(spec):
    intr = small_intrinsics(40, 30, f=35.0)
    depth, _, _ = render_sphere(intr, 30, 40, centre=(0.1, 0.0, 2.0), radius=0.9)
    window = 7 if "window=7" in spec else 5
    normals = gs.estimate_normals(depth, intr, window=window)
    s = gs.sample(depth, 20, sampler=spec, intrinsics=intr, normals=normals, seed=1)
    assert not callable(s._weights)


def test_stratified_by_proposal_counts_cells_exactly_where_the_quotas_bind():
    # K = 4 cells of 15×15 pixels, and only one holds depth: the 2×3 plane. The quotas need
    # its exact count of reliable pixels (found 2, then 4 of them, then all 6: the cell gets
    # all 4 samples), and its draws by rejection often run out of patience (6 of 225 pixels)
    # and finish from the urn. The set drawn must follow successive draws ∝ cos θ.
    depth, intr, cosine, flat = embedded_plane()
    law: dict[tuple, float] = {}
    for order, p in successive_draw_law(cosine, 4).items():
        key = tuple(sorted(flat[list(order)]))
        law[key] = law.get(key, 0.0) + p
    rng = np.random.default_rng(2)
    draws = []
    for _ in range(2000):
        s = gs.sample(depth, 4, sampler="stratified:weight=geometry", intrinsics=intr, rng=rng)
        assert callable(s._weights)
        draws.append(tuple(sorted(s.rows * depth.shape[1] + s.cols)))
    assert fit_p_value(draws, law) > 1e-3
    with pytest.raises(NotEnoughPixelsError, match="only 6 pixels with a positive reliability"):
        gs.sample(depth, 7, sampler="stratified:weight=geometry", intrinsics=intr, seed=0)


def test_stratified_by_proposal_is_reproducible_and_one_per_cell():
    depth, intr, _ = tilted_plane(48, 64, focal=64.0)
    depth[::3, ::2] = 0  # every cell keeps reliable pixels: one sample each
    s = gs.sample(depth, 40, sampler="stratified:weight=geometry,beta=2", intrinsics=intr, seed=9)
    again = gs.sample(depth, 40, sampler="stratified:weight=geometry,beta=2", intrinsics=intr, seed=9)
    np.testing.assert_array_equal(s.rows * 64 + s.cols, again.rows * 64 + again.cols)
    assert callable(s._weights) and s.k == 40 and len(set(s.rows * 64 + s.cols)) == 40
    np.testing.assert_array_equal(s.weights, gs.reliability(depth, intr, beta=2))
    assert (s.weights[s.rows, s.cols] > 0).all()
    row_edges, col_edges = stratified_grid(depth.shape, 40)
    assert np.bincount(cell_of(s.rows, s.cols, row_edges, col_edges)).max() == 1
