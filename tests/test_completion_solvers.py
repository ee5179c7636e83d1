"""The fast paths of the completion backends against their references.

- ``colorization`` with ``solver=multigrid`` (GMRES + the grid multigrid of
  :mod:`geosparse.completion.multigrid`) against the direct sparse solve of the same system;
- ``linear`` (triangles rasterised on the pixel grid, each hole triangulated from the valid
  pixels around it) against scipy's ``LinearNDInterpolator`` and against the Delaunay cells of
  all the valid pixels.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import sparse as sp
from scipy.interpolate import LinearNDInterpolator
from scipy.spatial import Delaunay

from geosparse import fill
from geosparse.completion import colorization, get_backend
from geosparse.completion import multigrid as mg
from geosparse.completion.colorization import (
    affinity_weights,
    colorization_affinity,
    colorization_system,
    grey_level,
)
from geosparse.completion.interpolation import linear_fill, nearest_fill
from geosparse.errors import ConfigError
from geosparse.holes import fill_small_holes, hole_corners, label_holes


# ----------------------------------------------------------------------------- frames
def _scene(h, w, n, seed, noise=25):
    """A textured image with edges (so that the affinities vary over orders of magnitude) and
    n sparse depths."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:h, 0:w]
    grey = 60 + 120 * (cols > w // 3) + 50 * (rows > h // 2) + rng.integers(0, noise + 1, (h, w))
    rgb = np.repeat(np.clip(grey, 0, 255)[..., None], 3, axis=2).astype(np.uint8)
    sparse = np.zeros((h, w), np.float32)
    flat = rng.choice(h * w, size=n, replace=False)
    sparse.ravel()[flat] = rng.uniform(0.5, 5.0, size=n).astype(np.float32)
    return rgb, sparse


def _direct(rgb, sparse):
    """float64 direct solve of L_uu u = −L_uk k (the reference system, as built before)."""
    known = sparse.ravel() > 0
    values = sparse.ravel().astype(np.float64)
    laplacian = sp.identity(known.size, format="csr") - colorization_affinity(grey_level(rgb))
    rows = laplacian[~known]
    unknown = sp.linalg.spsolve(rows[:, ~known].tocsc(), -(rows[:, known] @ values[known]))
    dense = values.copy()
    dense[~known] = unknown
    return dense.reshape(sparse.shape), rows[:, ~known], -(rows[:, known] @ values[known])


def _stencil_matrix(stencil):
    """The (H·W, H·W) CSR matrix of an (H, W, 9) stencil, pixels in raster order."""
    return sp.csr_matrix(mg.dense_matrix(stencil))


# ----------------------------------------------------------------------------- colorization system
@pytest.mark.parametrize("shape", [(9, 13), (1, 17), (17, 1), (2, 2), (24, 31)])
def test_affinity_weights_are_the_sparse_affinity_before_normalisation(shape):
    rgb, _ = _scene(*shape, 1, seed=4)
    grey = grey_level(rgb)
    weights = affinity_weights(grey)
    normalised = weights / weights.sum(axis=2, keepdims=True)
    expected = colorization_affinity(grey).toarray()
    np.testing.assert_allclose(_stencil_matrix(normalised).toarray(), expected, rtol=1e-12, atol=1e-15)
    assert np.all(weights[..., 4] == 0)


def test_the_affinity_is_not_symmetric():
    # the reason for a non-symmetric solver: a_rs uses c_r and a_sr uses c_s
    grey = grey_level(_scene(20, 24, 1, seed=0)[0])
    weights = _stencil_matrix(affinity_weights(grey)).toarray()
    assert np.abs(weights - weights.T).max() > 0.5


def test_colorization_system_is_the_sliced_laplacian():
    rgb, sparse = _scene(15, 22, 9, seed=2)
    stencil, rhs = colorization_system(grey_level(rgb), sparse)
    _, system, expected_rhs = _direct(rgb, sparse)
    known = sparse.ravel() > 0
    full = _stencil_matrix(stencil).toarray()
    np.testing.assert_allclose(full[np.ix_(~known, ~known)], system.toarray(), rtol=1e-12, atol=1e-15)
    assert not full[np.ix_(~known, known)].any()  # the couplings to known pixels went to the right side
    np.testing.assert_array_equal(full[np.ix_(known, known)], np.eye(known.sum()))
    np.testing.assert_allclose(rhs[1:-1, 1:-1].ravel()[~known], expected_rhs, rtol=1e-12)
    assert not rhs[1:-1, 1:-1].ravel()[known].any() and not rhs[0].any() and not rhs[:, -1].any()


# ----------------------------------------------------------------------------- multigrid pieces
def _poisson(h, w, fixed):
    """5-point Laplacian with Dirichlet pixels, as a stencil (identity rows, no coupling to them)."""
    stencil = np.zeros((h, w, 9))
    stencil[..., 4] = 4.0
    rows, cols = np.mgrid[0:h, 0:w]
    for o in (1, 3, 5, 7):
        nr, nc = rows + o // 3 - 1, cols + o % 3 - 1
        inside = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w)
        to_fixed = np.zeros_like(inside)
        to_fixed[inside] = fixed[nr[inside], nc[inside]]
        stencil[..., o] = np.where(inside & ~to_fixed, -1.0, 0.0)
    stencil[fixed] = 0.0
    stencil[fixed, 4] = 1.0
    return stencil


def _padded(values):
    out = np.zeros((values.shape[0] + 2, values.shape[1] + 2))
    out[1:-1, 1:-1] = values
    return out


@pytest.mark.parametrize("shape", [(33, 33), (40, 57)])
def test_v_cycle_converges_fast_on_a_poisson_problem(shape):
    h, w = shape
    fixed = np.zeros(shape, bool)
    fixed[0] = True
    stencil = _poisson(h, w, fixed)
    hierarchy = mg.build_hierarchy(stencil, fixed)
    assert hierarchy.levels >= 3
    rng = np.random.default_rng(0)
    b = _padded(np.where(fixed, 0.0, rng.standard_normal(shape)))
    x, r = np.zeros_like(b), np.zeros_like(b)
    norms = []
    for _ in range(6):
        mg.residual(stencil, x, b, r)
        norms.append(np.linalg.norm(r))
        x += mg.v_cycle(hierarchy, r, np.zeros_like(b))
    # about 0.1 per cycle for black-box multigrid with ILU smoothing on Poisson
    assert norms[-1] / norms[0] < 0.3**5


def test_small_grids_are_solved_exactly_on_the_coarsest_level():
    rgb, sparse = _scene(12, 15, 4, seed=1)  # 180 pixels ≤ COARSEST: a single, dense level
    stencil, rhs = colorization_system(grey_level(rgb), sparse)
    hierarchy = mg.build_hierarchy(stencil, sparse > 0)
    assert hierarchy.levels == 1
    x = mg.v_cycle(hierarchy, rhs, np.zeros_like(rhs))
    reference, _, _ = _direct(rgb, sparse)
    np.testing.assert_allclose(x[1:-1, 1:-1][sparse == 0], reference[sparse == 0], rtol=1e-9)


@pytest.mark.parametrize("shape", [(1, 40), (40, 1)])
def test_ilu_of_a_single_line_is_the_exact_factorisation(shape):
    rgb, sparse = _scene(*shape, 3, seed=5)
    stencil, rhs = colorization_system(grey_level(rgb), sparse)
    lower, upper = mg.incomplete_lu(stencil)
    x = np.zeros_like(rhs)
    mg.ilu_solve(lower, upper, rhs, x)  # a tridiagonal matrix has no fill: ILU(0) is LU
    residual = np.zeros_like(rhs)
    mg.residual(stencil, x, rhs, residual)
    assert np.abs(residual).max() < 1e-6 * np.abs(rhs).max()  # float32 factors


def test_gmres_stops_on_the_stated_relative_residual():
    rgb, sparse = _scene(40, 52, 12, seed=3)
    stencil, rhs = colorization_system(grey_level(rgb), sparse)
    hierarchy = mg.build_hierarchy(stencil, sparse > 0)
    shape = rhs.shape

    def apply(v):
        out = np.zeros(shape)
        mg.apply_stencil(stencil, v.reshape(shape), out)
        return out.ravel()

    def precondition(v):
        return mg.v_cycle(hierarchy, v.reshape(shape), np.zeros(shape)).ravel()

    iterations = []
    for tol in (1e-4, 1e-7, 1e-10):
        result = mg.gmres(apply, precondition, rhs.ravel(), np.zeros(rhs.size), tol, 500, restart=8)
        explicit = np.linalg.norm(rhs.ravel() - apply(result.x)) / np.linalg.norm(rhs)
        assert result.converged and result.residual <= tol
        assert explicit == pytest.approx(result.residual, rel=1e-6)
        iterations.append(result.iterations)
    assert iterations == sorted(iterations) and iterations[-1] > 8  # restarts were exercised
    capped = mg.gmres(apply, precondition, rhs.ravel(), np.zeros(rhs.size), 1e-12, 2, restart=8)
    assert not capped.converged and capped.iterations == 2 and capped.residual > 1e-12


#: A faint texture (grey levels 60–63 on the flat parts) on which the restriction from Lᵀ,
#: divided by the bare collapsed diagonals, had weights up to 132 and a negative coarse diagonal:
#: the V-cycle on its own grew the residual 1e18-fold a cycle, and GMRES stagnated at a relative
#: residual of 2 after one restart cycle (1 of 450 such frames; 5 of 108 synthetic sensor units).
FAINT = dict(h=48, w=64, n=30, seed=5, noise=3)


@pytest.mark.parametrize("frame", [FAINT, dict(h=40, w=52, n=12, seed=3, noise=25)])
def test_transfer_weights_are_non_negative_and_sum_to_at_most_one(frame):
    rgb, sparse = _scene(**frame)
    stencil, _ = colorization_system(grey_level(rgb), sparse)
    hierarchy = mg.build_hierarchy(stencil, sparse > 0)
    assert hierarchy.levels >= 3
    assert (mg.transposed(stencil).sum(axis=2) < -0.5).any()  # columns that cancel their diagonal
    for weights in hierarchy.interpolations + hierarchy.restrictions:
        assert weights.min() >= 0.0 and weights.sum(axis=2).max() <= 1.0 + 1e-12
    for coarse in hierarchy.stencils[1:]:
        assert coarse[..., 4].min() > 0.0


def test_v_cycle_contracts_on_its_own_where_unbounded_weights_diverged():
    rgb, sparse = _scene(**FAINT)
    stencil, b = colorization_system(grey_level(rgb), sparse)
    hierarchy = mg.build_hierarchy(stencil, sparse > 0)
    x, r = np.zeros_like(b), np.zeros_like(b)
    norms = []
    for _ in range(7):
        mg.residual(stencil, x, b, r)
        norms.append(np.linalg.norm(r))
        x += mg.v_cycle(hierarchy, r, np.zeros_like(b))
    assert all(later < earlier for earlier, later in zip(norms, norms[1:]))
    assert norms[-1] / norms[0] < 1e-2  # ≈ 1.6e-3 in 6 cycles


# ----------------------------------------------------------------------------- colorization solvers
@pytest.mark.parametrize(
    "shape, n, noise",
    [((48, 64), 20, 25), ((37, 53), 9, 25), ((64, 23), 5, 25), ((1, 300), 3, 0), ((300, 1), 3, 0)],
)
def test_multigrid_colorization_agrees_with_the_direct_solve(shape, n, noise):
    # (on a single line a noisy texture makes chains of one-way couplings and a system whose
    # condition number reaches 1e12, where no residual bounds the error: the thin frames are flat
    # on either side of their edge)
    rgb, sparse = _scene(*shape, n, seed=shape[0], noise=noise)
    reference, _, _ = _direct(rgb, sparse)
    tight = get_backend("colorization:tol=1e-10").complete(rgb, sparse)
    # float32 output: agreement to its rounding once the residual is 1e-10
    np.testing.assert_allclose(tight, reference, rtol=2e-6, atol=1e-6)
    default = get_backend("colorization").complete(rgb, sparse)
    assert np.abs(default - reference).max() < 1e-3  # tol 1e-6: well under a millimetre here
    np.testing.assert_array_equal(default[sparse > 0], sparse[sparse > 0])


def test_multigrid_colorization_converges_where_the_v_cycle_diverged():
    rgb, sparse = _scene(**FAINT)
    reference, _, _ = _direct(rgb, sparse)
    default = get_backend("colorization").complete(rgb, sparse)
    assert np.abs(default - reference).max() < 1e-4  # 2.6e-5 at tol 1e-6
    tight = get_backend("colorization:solver=multigrid,tol=1e-10").complete(rgb, sparse)
    np.testing.assert_allclose(tight, reference, rtol=2e-6, atol=1e-6)


@pytest.mark.slow
def test_multigrid_colorization_on_the_synthetic_sensor_units_that_stagnated():
    # the four failures of 576 units of the synthetic-room evaluation (≈ 10 s: 4 direct solves)
    from geosparse.datasets import open_dataset
    from geosparse.evaluation.units import draw_unit_sample, prepare_frame

    dataset = open_dataset("synthetic", frames=9, seed=0, width=320, height=240, protocol="sensor")
    for position, k in ((0, 100), (2, 300), (5, 300), (8, 300)):
        frame, normals, _ = prepare_frame(dataset, position, "depth")
        drawn = draw_unit_sample(frame, normals, k, "poisson-disk:weight=geometry", 0, "depth")
        direct = get_backend("colorization:solver=direct").complete(frame.rgb, drawn.depth)
        default = get_backend("colorization").complete(frame.rgb, drawn.depth)
        difference = np.abs(default - direct)[drawn.depth == 0]
        assert np.isfinite(direct).all()
        # measured: 99th percentile 0.13–0.75 mm, largest 0.8–2.3 mm
        assert np.percentile(difference, 99) < 2e-3 and difference.max() < 1e-2, frame.id


def test_colorization_solvers_and_their_default():
    assert get_backend("colorization").solver == "multigrid"
    rgb, sparse = _scene(20, 28, 10, seed=3)
    direct = get_backend("colorization:solver=direct").complete(rgb, sparse)
    multigrid = get_backend("colorization:solver=multigrid,tol=1e-10").complete(rgb, sparse)
    np.testing.assert_allclose(multigrid, direct, atol=1e-5)


def test_multigrid_colorization_that_does_not_converge_says_so():
    rgb, sparse = _scene(48, 64, 6, seed=1)
    with pytest.raises(
        ConfigError, match="multigrid GMRES reached a relative residual of .* in 1 iterations"
    ):
        get_backend("colorization:tol=1e-12,max_iter=1").complete(rgb, sparse)


def test_all_pixels_known_is_returned_as_is():
    rgb, _ = _scene(8, 9, 1, seed=0)
    sparse = np.linspace(1, 2, 72, dtype=np.float32).reshape(8, 9)
    for spec in ("colorization", "linear"):
        np.testing.assert_array_equal(get_backend(spec).complete(rgb, sparse), sparse)


# ----------------------------------------------------------------------------- linear
def _scipy_linear(sparse):
    """LinearNDInterpolator over the positive pixels, nearest outside the hull (the old backend)."""
    rows, cols = np.nonzero(sparse > 0)
    h, w = sparse.shape
    pixels = np.mgrid[0:h, 0:w].reshape(2, -1).T.astype(np.float64)
    inside = LinearNDInterpolator(
        np.column_stack([rows, cols]).astype(np.float64), sparse[rows, cols].astype(np.float64)
    )(pixels).reshape(h, w)
    return np.where(np.isnan(inside), nearest_fill(sparse), inside)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), h=st.integers(3, 40), w=st.integers(3, 40), n=st.integers(3, 60))
def test_linear_matches_scipy_on_sparse_points(seed, h, w, n):
    rng = np.random.default_rng(seed)
    sparse = np.zeros((h, w), np.float32)
    n = min(n, h * w // 3)
    sparse.ravel()[rng.choice(h * w, size=n, replace=False)] = rng.uniform(0.5, 5.0, n).astype(np.float32)
    rows, cols = np.nonzero(sparse)
    assume(np.linalg.matrix_rank(np.column_stack([rows - rows[0], cols - cols[0]])) >= 2)  # else nearest
    labels, count = label_holes(sparse > 0)
    _check_delaunay_values(sparse, linear_fill(sparse))  # the small holes' own triangulation
    # one hole with every point beside it, triangulated by Qhull (as K = 500 at 640×480 is):
    # the triangulation of all the points that scipy makes, ties included
    assume(count == 1 and hole_corners(labels, count)[1].size == n)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(fill, "SMALL_HOLE_CORNERS", 2)
        np.testing.assert_allclose(linear_fill(sparse), _scipy_linear(sparse), rtol=1e-5)


@pytest.mark.parametrize("seed", range(3))
def test_linear_on_more_sparse_points_than_a_small_hole_has_corners_is_scipys(seed):
    rng = np.random.default_rng(seed)
    sparse = np.zeros((48, 64), np.float32)
    n = fill.SMALL_HOLE_CORNERS + 40
    sparse.ravel()[rng.choice(sparse.size, size=n, replace=False)] = rng.uniform(0.5, 5.0, n)
    labels, count = label_holes(sparse > 0)
    assert count == 1 and hole_corners(labels, count)[1].size == n
    np.testing.assert_allclose(linear_fill(sparse), _scipy_linear(sparse), rtol=1e-6)


def test_linear_pixels_on_shared_edges_and_the_hull():
    # corners and centre of a square: every pixel of the two diagonals lies on a triangle edge,
    # those of the square's sides on the hull
    sparse = np.zeros((21, 21), np.float32)
    for (r, c), z in zip([(0, 0), (0, 20), (20, 0), (20, 20), (10, 10)], [1.0, 2.0, 3.0, 5.0, 4.0]):
        sparse[r, c] = z
    np.testing.assert_allclose(linear_fill(sparse), _scipy_linear(sparse), rtol=1e-6)
    # a plane through lattice points on many edges is reproduced everywhere inside the hull
    rows, cols = np.mgrid[0:30, 0:41]
    plane = (1 + 0.01 * rows + 0.02 * cols).astype(np.float32)
    sparse = np.where((rows % 6 == 0) & (cols % 8 == 0), plane, 0).astype(np.float32)
    np.testing.assert_allclose(linear_fill(sparse)[:25, :41], plane[:25, :41], rtol=1e-6)


def _in_circle(a, b, c, d):
    """> 0 where the points d (N, 2) lie strictly inside the circle through a, b, c (int64, exact)."""
    rows = [p - d for p in (a, b, c)]
    m = [np.stack([r[:, 0], r[:, 1], r[:, 0] ** 2 + r[:, 1] ** 2], axis=1) for r in rows]
    det = (
        m[0][:, 0] * (m[1][:, 1] * m[2][:, 2] - m[1][:, 2] * m[2][:, 1])
        - m[0][:, 1] * (m[1][:, 0] * m[2][:, 2] - m[1][:, 2] * m[2][:, 0])
        + m[0][:, 2] * (m[1][:, 0] * m[2][:, 1] - m[1][:, 1] * m[2][:, 0])
    )
    orientation = np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    return det * orientation


def _check_delaunay_values(sparse, dense):
    """Every missing pixel inside the hull of the valid ones holds the blend of some Delaunay
    triangle of all the valid pixels that contains it: a triangle of the corners of its
    Delaunay cell (the valid pixels on the empty circle of scipy's triangle there, which are
    all co-circular, so that each of their triangles is Delaunay); outside the hull, the
    nearest valid pixel. Returns the share of the pixels inside whose cell has four or more
    corners (where the triangulation is not unique)."""
    points = np.argwhere(sparse > 0).astype(np.int64)
    triangulation = Delaunay(points.astype(np.float64))
    missing = np.argwhere(sparse == 0)
    simplex = triangulation.find_simplex(missing.astype(np.float64))
    out = missing[simplex < 0]
    np.testing.assert_array_equal(dense[tuple(out.T)], nearest_fill(sparse)[tuple(out.T)])
    cells, ties = {}, 0
    for (r, c), t in zip(missing[simplex >= 0], simplex[simplex >= 0]):
        if t not in cells:
            side = _in_circle(*points[triangulation.simplices[t]], points)
            assert not (side > 0).any()
            cells[t] = points[side == 0]
        cell = cells[t]
        ties += len(cell) > 3
        options = []
        for a, b, q in itertools.combinations(cell, 3):
            area = (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])
            if area == 0:
                continue
            wa = ((q[0] - b[0]) * (c - b[1]) - (q[1] - b[1]) * (r - b[0])) / area
            wb = ((a[0] - q[0]) * (c - q[1]) - (a[1] - q[1]) * (r - q[0])) / area
            if min(wa, wb, 1 - wa - wb) >= -1e-12:
                options.append(
                    wa * sparse[tuple(a)] + wb * sparse[tuple(b)] + (1 - wa - wb) * sparse[tuple(q)]
                )
        assert np.min(np.abs(np.array(options) - dense[r, c])) <= 1e-5 * dense[r, c], (r, c)
    return ties / max(1, int((simplex >= 0).sum()))


@pytest.mark.parametrize("seed", range(6))
def test_linear_on_dense_input_interpolates_in_delaunay_triangles_of_all_points(seed):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(12, 36, 2)
    depth = (1 + rng.random((h, w))).astype(np.float32)
    holes = rng.random((h, w)) < [0.05, 0.2, 0.5][seed % 3]
    holes[rng.integers(0, h), :] = seed % 2 == 0  # a missing row reaching both borders, sometimes
    sparse = np.where(holes, 0, depth).astype(np.float32)
    ties = _check_delaunay_values(sparse, linear_fill(sparse))
    assert ties > 0  # the grid's co-circular cells are exercised


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    h=st.integers(3, 30),
    w=st.integers(3, 30),
    share=st.sampled_from([0.03, 0.3, 0.7, 0.9, 0.97]),
    blobs=st.integers(0, 3),
)
def test_linear_fills_any_mix_of_holes_from_delaunay_triangles(seed, h, w, share, blobs):
    rng = np.random.default_rng(seed)
    known = rng.random((h, w)) < share
    rows, cols = np.mgrid[0:h, 0:w]
    for _ in range(blobs):  # round holes: many co-circular corners
        r0, c0, radius = rng.integers(0, h), rng.integers(0, w), rng.integers(1, 6)
        known &= (rows - r0) ** 2 + (cols - c0) ** 2 > radius**2
    sparse = np.where(known, rng.uniform(0.5, 5.0, (h, w)), 0).astype(np.float32)
    r, c = np.nonzero(known)
    assume(r.size >= 3 and np.linalg.matrix_rank(np.column_stack([r - r[0], c - c[0]])) >= 2)
    dense = linear_fill(sparse)
    np.testing.assert_array_equal(dense[known], sparse[known])
    _check_delaunay_values(sparse, dense)


@pytest.mark.parametrize("seed", range(4))
def test_delaunay_corners_of_a_hole_are_the_valid_pixels_beside_it(seed):
    # the fact the hole-wise triangulation rests on, on scipy's triangulation of all the points
    rng = np.random.default_rng(seed)
    h, w = rng.integers(10, 40, 2)
    known = rng.random((h, w)) < [0.1, 0.5, 0.8, 0.95][seed]
    points = np.argwhere(known)
    triangulation = Delaunay(points.astype(np.float64))
    labels, count = label_holes(known)
    start, corners = hole_corners(labels, count)
    beside = {k: set(corners[start[k] : start[k + 1]].tolist()) for k in range(1, count + 1)}
    missing = np.argwhere(~known)
    simplex = triangulation.find_simplex(missing.astype(np.float64))
    for (r, c), t in zip(missing[simplex >= 0], simplex[simplex >= 0]):
        flat = {int(a * w + b) for a, b in points[triangulation.simplices[t]]}
        assert flat <= beside[labels[r, c]]


def test_hole_corners_are_the_valid_4_neighbours_of_each_hole():
    rng = np.random.default_rng(3)
    known = rng.random((17, 23)) < 0.6
    labels, count = label_holes(known)
    start, corners = hole_corners(labels, count)
    padded = np.pad(labels, 1)
    for k in range(1, count + 1):
        near = np.zeros_like(known)
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            near |= padded[1 + dr : 1 + dr + 17, 1 + dc : 1 + dc + 23] == k
        np.testing.assert_array_equal(corners[start[k] : start[k + 1]], np.flatnonzero(near & known))
    assert start[1] == 0 and start[-1] == corners.size


def test_small_holes_triangulate_co_circular_corners_once():
    # a single missing pixel: its 4 neighbours are co-circular (either diagonal is Delaunay) and
    # the pixel lies on both diagonals, so it gets the mean of one opposite pair; a 3×3 hole's
    # 12 corners: every pixel inside gets a blend of its Delaunay cell, each written once
    for size, expected in ((1, {2.0, 3.0}), (3, None)):
        sparse = np.zeros((size + 4, size + 4), np.float32)
        sparse[1 : size + 3, 1 : size + 3] = 1 + np.arange((size + 2) ** 2).reshape(size + 2, size + 2) % 7
        sparse[2 : size + 2, 2 : size + 2] = 0
        if size == 1:
            sparse[1, 2], sparse[3, 2], sparse[2, 1], sparse[2, 3] = 1.0, 3.0, 2.0, 4.0
        labels, count = label_holes(sparse > 0)
        start, corners = hole_corners(labels, count)
        out = np.zeros_like(sparse)
        done = fill_small_holes(start, corners, labels, sparse.ravel().astype(np.float64), 64, out)
        assert done[1:].all()
        inner = labels == labels[2, 2]
        assert (out[inner] > 0).all()
        if expected:
            assert float(out[2, 2]) in expected
        _check_delaunay_values(sparse, np.where(inner, out, linear_fill(sparse)))


# ----------------------------------------------------------------------------- per-frame cache
def test_colorization_shares_the_image_affinities_between_the_units_of_a_frame():
    rgb, sparse = _scene(20, 24, 30, seed=4)
    weights = colorization.frame_weights(rgb)
    assert colorization.frame_weights(rgb.copy()) is weights  # same content: computed once
    grey = grey_level(rgb)
    unnormalised = affinity_weights(grey)
    np.testing.assert_allclose(weights, unnormalised / unnormalised.sum(axis=2, keepdims=True), rtol=1e-15)
    for a, b in zip(
        colorization_system(grey, sparse, weights), colorization_system(grey, sparse), strict=True
    ):
        np.testing.assert_array_equal(a, b)
    changed = rgb.copy()
    changed[3, 5] = 255 - changed[3, 5]  # one pixel: another image, other affinities
    assert not np.array_equal(colorization.frame_weights(changed), weights)
    for spec in ("colorization", "colorization:solver=direct"):
        backend = get_backend(spec)
        first = backend.complete(rgb, sparse)
        other = backend.complete(changed, sparse)
        np.testing.assert_array_equal(backend.complete(rgb, sparse), first)
        np.testing.assert_array_equal(get_backend(spec).complete(changed, sparse), other)
        assert not np.array_equal(first, other)
