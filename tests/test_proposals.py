"""The geometry sampler's draws by rejection from uniform proposals (normals only where
proposed), against the whole-image normals and the exact successive-draw law."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import geosparse as gs
from geosparse.errors import NotEnoughPixelsError
from geosparse.geometry import DEFAULT_BETA
from geosparse.geometry.normals_at import cosine_of_pixel, pixel_scratch, view_cosine_at, window_geometry
from geosparse.samplers.poisson_disk import throw_darts
from geosparse.samplers.spatial import (
    cell_of,
    poisson_disk_radius_bound,
    poisson_disk_start_radius,
    stratified_grid,
)
from geosparse.validation import as_depth

from . import reference_samplers
from .conftest import render_sphere, small_intrinsics
from .exact_laws import fit_p_value, successive_draw_law, tilted_plane


@pytest.mark.slow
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
    # one pixel at a time (the Poisson-disk draws): the same
    frame, scratch = (
        window_geometry(as_depth(depth, allow_nonfinite=True), intr, window, min_points),
        pixel_scratch(),
    )
    single = np.array([cosine_of_pixel(*frame, int(p), scratch) for p in pixels[:64]], np.float32)
    np.testing.assert_array_equal(single > 0, full.valid.ravel()[pixels[:64]])
    np.testing.assert_allclose(single, full.view_cosine().ravel()[pixels[:64]], rtol=0, atol=2e-6)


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
        s = gs.sample(depth, 2, sampler="geometry", intrinsics=intr, rng=rng)
        by_proposal += callable(s._weights)
        draws.append(tuple(s.rows * depth.shape[1] + s.cols))
    assert 300 < by_proposal < 2700
    assert fit_p_value(draws, law) > 1e-3


def test_too_few_reliable_pixels_raise_or_are_all_taken():
    depth, intr, _, flat = embedded_plane()
    with pytest.raises(NotEnoughPixelsError, match="only 6 pixels with a positive reliability"):
        gs.sample(depth, 7, sampler="geometry", intrinsics=intr, seed=0)
    s = gs.sample(depth, 7, sampler="geometry", intrinsics=intr, seed=0, allow_fewer=True)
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


def relaxation_law_of_sets(weights, k, n):
    """Exact law of the sorted set drawn by the relaxation with the radii of N = ``n``."""
    law = reference_samplers.relaxation_law(
        weights, k, poisson_disk_start_radius(weights.shape, n, k) ** 2, poisson_disk_radius_bound(n, k) ** 2
    )
    sets: dict[tuple, float] = {}
    for (flat, _), p in law.items():
        sets[flat] = sets.get(flat, 0.0) + p
    return law, sets


@pytest.mark.parametrize("beta", [None, 2.0])
def test_poisson_disk_by_proposal_follows_the_relaxation_law(beta):
    # The 2×3 plane (cos θ exact), K = 3: maximal sets at the start radius mixed with sets after
    # one or two shrinks; every pixel is scored only when drawn and kept with probability cos^β.
    depth, intr, cosine = tilted_plane(2, 3)
    b = DEFAULT_BETA if beta is None else beta
    _, law = relaxation_law_of_sets(cosine**b, 3, 6)
    spec = "poisson-disk:weight=geometry" + ("" if beta is None else f",beta={beta}")
    rng = np.random.default_rng(21)
    draws = []
    for _ in range(4000):
        s = gs.sample(depth, 3, sampler=spec, intrinsics=intr, rng=rng)
        assert callable(s._weights)
        draws.append(tuple(sorted(s.rows * 3 + s.cols)))
    assert fit_p_value(draws, law) > 1e-3


def test_poisson_disk_rounds_that_reopen_only_pixels_of_weight_zero_jump_as_the_weights_do():
    # A 4×6 checkerboard of the tilted plane: the 12 pixels between have no depth but enter
    # the urn with the bound 1 (they score 0 when drawn). Covered by accepted pixels and let in
    # again by a shrink, they must leave the law of (set, final radius) as the known weights
    # give it: a reopening that lets in only them lets in nothing, and r jumps to the largest
    # distance below (shrinking on instead gives radii the law does not have, e.g. r² = 3.38).
    h, w, k = 4, 6, 3
    depth, intr, cosine = tilted_plane(h, w, focal=3.0)
    board = np.add.outer(np.arange(h), np.arange(w)) % 2 == 0
    depth = np.where(board, depth, 0).astype(np.float32)
    law, _ = relaxation_law_of_sets(np.where(board, cosine, 0), k, h * w)
    law = {(flat, round(r2, 9)): p for (flat, r2), p in law.items()}
    assert len({r2 for _, r2 in law}) == 2
    frame = window_geometry(depth, intr, 5, 5)
    rng = np.random.default_rng(1)
    draws = []
    for _ in range(4000):
        envelope, score = np.ones(h * w, np.float32), np.full(h * w, -1, np.float32)
        flat, radius = throw_darts(envelope, score, frame, 1.0, depth.shape, h * w, k, rng, None)
        draws.append((tuple(sorted(flat)), round(radius**2, 9)))
    assert fit_p_value(draws, law) > 1e-3


@pytest.mark.parametrize("normals_given", [True, False])
def test_poisson_disk_by_proposal_refuses_and_allows_fewer_like_the_whole_map(normals_given):
    depth, intr, _, flat = embedded_plane()
    normals = gs.estimate_normals(depth, intr) if normals_given else None
    with pytest.raises(NotEnoughPixelsError, match="only 6 pixels with a positive reliability"):
        gs.sample(depth, 7, sampler="poisson-disk:weight=geometry", intrinsics=intr, normals=normals, seed=0)
    s = gs.sample(
        depth,
        7,
        sampler="poisson-disk:weight=geometry",
        intrinsics=intr,
        normals=normals,
        seed=0,
        allow_fewer=True,
    )
    assert sorted(s.rows * depth.shape[1] + s.cols) == sorted(flat)
    with pytest.raises(NotEnoughPixelsError, match="fit at min_distance=3"):
        gs.sample(
            depth,
            3,
            sampler="poisson-disk:weight=geometry,min_distance=3",
            intrinsics=intr,
            normals=normals,
            seed=0,
        )


def test_stratified_by_proposal_quotas_are_those_of_the_exact_counts_when_a_partial_count_binds():
    # 2×3 cells of 10×10 for K = 5; cells A (0) and B (2) are full of plane, cell S (1) has
    # one pixel with depth (its window reaches into A), the others none. Scored only up to 2
    # reliable pixels, A and B would be capped at 2 and the quotas always (2, 1, 2); with the
    # exact counts an extra share that S cannot take goes to A or B: (2, 1, 2) with
    # probability 2/3, (3, 1, 1) and (1, 1, 3) with 1/6 each.
    plane, intr, _ = tilted_plane(20, 30, focal=40.0)
    depth = np.zeros_like(plane)
    depth[:10, :10], depth[:10, 20:] = plane[:10, :10], plane[:10, 20:]
    depth[5, 10] = plane[5, 10]
    row_edges, col_edges = stratified_grid(depth.shape, 5)
    assert row_edges.tolist() == [0, 10, 20] and col_edges.tolist() == [0, 10, 20, 30]
    law = {(2, 1, 2): 2 / 3, (3, 1, 1): 1 / 6, (1, 1, 3): 1 / 6}
    rng = np.random.default_rng(4)
    draws = []
    for _ in range(1200):
        s = gs.sample(depth, 5, sampler="stratified:weight=geometry", intrinsics=intr, rng=rng)
        assert callable(s._weights)
        per_cell = np.bincount(cell_of(s.rows, s.cols, row_edges, col_edges), minlength=6)
        draws.append(tuple(per_cell[:3]))
    assert fit_p_value(draws, law) > 1e-3
