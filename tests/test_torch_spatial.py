"""The batched stratified and Poisson-disk samplers of geosparse.torch against the NumPy path's laws."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

import geosparse as gs
from geosparse.errors import ConfigError, NotEnoughPixelsError
from geosparse.evaluation.metrics import coverage_distance
from geosparse.samplers.spatial import (
    cell_of,
    poisson_disk_radius_bound,
    poisson_disk_start_radius,
    stratified_grid,
)

from . import reference_samplers
from .exact_laws import fit_p_value, tilted_plane
from .test_samplers_extra import dart_throwing, min_pair_distance

torch = pytest.importorskip("torch")
gt = pytest.importorskip("geosparse.torch")
spatial = pytest.importorskip("geosparse.torch.spatial")

DEVICES = [
    "cpu",
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")),
]


def wavy(height: int, width: int, seed: int, holes: float = 0.15):
    """A wavy surface with holes (varied normals) and its intrinsics."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:height, 0:width]
    depth = (1.5 + 0.3 * np.sin(cols / 3.0) + 0.2 * np.cos(rows / 4.0)).astype(np.float32)
    depth[rng.random((height, width)) < holes] = 0
    return depth, gs.Intrinsics(0.8 * width, 0.8 * width, (width - 1) / 2, (height - 1) / 2)


# ----------------------------------------------------------------------------- contracts
@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("parallel", [True, False])
@pytest.mark.parametrize(
    "spec", ["stratified", "stratified:weight=geometry", "poisson-disk", "poisson-disk:weight=geometry"]
)
def test_contract_and_spacing(device, parallel, spec):
    scenes = [wavy(40, 56, seed) for seed in range(3)]
    depth = torch.from_numpy(np.stack([d for d, _ in scenes])).to(device)
    intrinsics = [intr for _, intr in scenes]
    k = 60

    def draw():
        generator = torch.Generator(device=device).manual_seed(2)
        return gt.sample(
            depth, k, sampler=spec, intrinsics=intrinsics, generator=generator, parallel=parallel
        )

    drawn, again = draw(), draw()
    assert torch.equal(drawn.indices, again.indices)
    assert drawn.indices.shape == (3, k) and drawn.sampler == spec
    for b, (d, intr) in enumerate(scenes):
        flat = drawn.indices[b].cpu().numpy()
        assert np.unique(flat).size == k
        allowed = gs.reliability(d, intr) > 0 if "geometry" in spec else d > 0
        assert allowed.ravel()[flat].all()
        np.testing.assert_array_equal(drawn.values[b].cpu().numpy(), d.ravel()[flat])
        if spec.startswith("poisson-disk"):
            radius = float(drawn.radius[b])
            rows, cols = np.divmod(flat, d.shape[1])
            assert min_pair_distance(rows, cols) >= radius
            assert radius >= poisson_disk_radius_bound(int(allowed.sum()), k)
        else:
            assert drawn.radius is None
            row_edges, col_edges = stratified_grid(d.shape, k)
            per_cell = np.bincount(cell_of(*np.divmod(flat, d.shape[1]), row_edges, col_edges))
            assert per_cell.max() <= 2  # ≈ K cells, a few of them empty of drawable pixels


def test_bad_options_and_too_few_pixels():
    depth = torch.ones(2, 12, 12)
    with pytest.raises(ConfigError, match="unknown options"):
        gt.sample(depth, 4, sampler="stratified:pick=max")
    with pytest.raises(ConfigError, match="weight"):
        gt.sample(depth, 4, sampler="poisson-disk:weight=curvy")
    with pytest.raises(ConfigError, match="intrinsics"):
        gt.sample(depth, 4, sampler="poisson-disk:weight=geometry")
    with pytest.raises(ConfigError, match="weight=geometry"):
        gt.sample(depth, 4, sampler="stratified:beta=2")
    with pytest.raises(ConfigError, match="min_distance"):
        gt.sample(depth, 4, sampler="poisson-disk:min_distance=0.5")
    with pytest.raises(NotEnoughPixelsError, match="min_distance"):
        gt.sample(depth, 10, sampler="poisson-disk:min_distance=9")
    depth[1, 3:, :] = 0
    for spec in ("stratified", "poisson-disk"):
        with pytest.raises(NotEnoughPixelsError, match="sample 1"):
            gt.sample(depth, 40, sampler=spec)


# ----------------------------------------------------------------------------- Poisson disk
def sequential_dart_throwing(keys: np.ndarray, width: int, r2: float) -> list[int]:
    """Dart throwing visiting the finite keys in increasing order (the obvious way): a pixel
    is accepted when its squared distance to every accepted one is at least r2."""
    accepted: list[int] = []
    for i in np.argsort(keys, kind="stable"):
        if np.isfinite(keys[i]) and all(
            (i // width - a // width) ** 2 + (i % width - a % width) ** 2 >= r2 for a in accepted
        ):
            accepted.append(int(i))
    return accepted


@settings(max_examples=30, deadline=None)
@given(
    h=st.integers(4, 40),
    w=st.integers(4, 40),
    density=st.floats(0.2, 1.0),
    seed=st.integers(0, 2**32 - 1),
    radii=st.lists(st.floats(1.0, 9.0), min_size=1, max_size=3),
    needed_frac=st.floats(0.05, 1.5),
)
def test_parallel_rounds_find_the_sequential_dart_throwing(h, w, density, seed, radii, needed_frac):
    # Given the keys, the rounds (cells of side ⌊r_min/√2⌋, local minima of their cells'
    # least live keys) must return exactly the first pixels of sequential dart throwing in key
    # order, per sample and per radius, whether the phase stops early or runs out of pixels.
    rng = np.random.default_rng(seed)
    batch = len(radii)
    keys = np.where(rng.random((batch, h * w)) < density, rng.random((batch, h * w)), np.inf)
    r2 = np.array(radii) ** 2
    expected = [sequential_dart_throwing(keys[b], w, r2[b]) for b in range(batch)]
    needed = [max(1, round(needed_frac * len(e))) for e in expected]
    nearest = torch.full((batch, h * w), torch.iinfo(torch.int32).max, dtype=torch.int32)
    found, jammed = spatial.dart_throwing_by_keys(
        torch.from_numpy(keys), w, torch.from_numpy(r2), torch.tensor(needed), nearest
    )
    for b in range(batch):
        got = found[b].tolist()
        assert len(got) >= min(needed[b], len(expected[b]))
        assert got[: needed[b]] == expected[b][: needed[b]]
        assert bool(jammed[b]) == (len(expected[b]) < needed[b])
        if jammed[b]:  # ran to the end: the nearest squared distances are exact below r²
            brute = np.array(
                [min(((i // w - a // w) ** 2 + (i % w - a % w) ** 2) for a in got) for i in range(h * w)]
            )
            close = brute < r2[b]
            np.testing.assert_array_equal(nearest[b].numpy()[close], brute[close])
            assert (nearest[b].numpy()[~close] >= r2[b]).all()


@pytest.mark.parametrize(("h", "w", "k"), [(2, 3, 3), (3, 4, 4), (3, 5, 4)])
def test_poisson_disk_follows_the_relaxation_law(h, w, k):
    # The exact law of the NumPy sampler (sample set, final radius; enumerated from the
    # documented process), met by 4000 samples of one batch.
    weights = tilted_plane(h, w)[2] if (h, w) == (2, 3) else (1 + np.arange(h * w) % 5).reshape(h, w) / 5
    n = h * w
    law = reference_samplers.relaxation_law(
        weights, k, poisson_disk_start_radius((h, w), n, k) ** 2, poisson_disk_radius_bound(n, k) ** 2
    )
    law = {(flat, round(r2, 9)): p for (flat, r2), p in law.items()}
    batch = torch.from_numpy(weights).expand(4000, h, w)
    indices, radius = spatial.poisson_disk_draws(batch, k, torch.Generator().manual_seed(5), parallel=True)
    draws = [
        (tuple(sorted(row)), round(r * r, 9))
        for row, r in zip(indices.tolist(), radius.tolist(), strict=True)
    ]
    assert fit_p_value(draws, law) > 1e-3


@pytest.mark.parametrize("parallel", [True, False])
def test_poisson_disk_takes_its_radii_from_the_pixels_it_is_told(parallel):
    # A checkerboard of weights on 4×6 with the radii of N = 24 (all pixels, as the geometry
    # sampler counts the pixels with depth) rather than the 12 positive weights: the law of
    # (set, final radius) of those radii, not of the default ones.
    h, w, k = 4, 6, 3
    board = np.add.outer(np.arange(h), np.arange(w)) % 2 == 0
    weights = np.where(board, (1 + np.arange(h * w) % 5).reshape(h, w) / 5, 0)
    law = reference_samplers.relaxation_law(
        weights, k, poisson_disk_start_radius((h, w), h * w, k) ** 2, poisson_disk_radius_bound(h * w, k) ** 2
    )
    law = {(flat, round(r2, 9)): p for (flat, r2), p in law.items()}
    batch = torch.from_numpy(weights).expand(2000, h, w)
    indices, radius = spatial.poisson_disk_draws(
        batch, k, torch.Generator().manual_seed(3), parallel=parallel, schedule_pixels=[h * w] * 2000
    )
    draws = [
        (tuple(sorted(row)), round(r * r, 9))
        for row, r in zip(indices.tolist(), radius.tolist(), strict=True)
    ]
    assert fit_p_value(draws, law) > 1e-3


def test_poisson_disk_at_a_fixed_distance_follows_dart_throwing():
    # Fixed r = 2 on the 2×3 plane (cos θ 0.083–0.98): the accepted pixels of dart throwing in
    # an order of successive draws ∝ cos θ, and their order; as the NumPy sampler's test.
    from .exact_laws import law_of

    weights = tilted_plane(2, 3)[2]
    law = law_of(lambda order: dart_throwing(order, 2, 2.0, 3), weights)
    assert min(len(key) for key in law) == 1 and max(len(key) for key in law) == 2
    # the phase itself (sample() raises where fewer than K fit)
    batch = torch.from_numpy(weights).expand(3000, 2, 3).contiguous()
    live = torch.ones(3000, 6, dtype=torch.bool)
    keys = spatial.draw_keys(batch.flatten(1), live, torch.Generator().manual_seed(9))
    found, _ = spatial.dart_throwing_by_keys(
        keys,
        3,
        torch.full((3000,), 4.0, dtype=torch.float64),
        torch.full((3000,), 2),
        torch.full((3000, 6), torch.iinfo(torch.int32).max, dtype=torch.int32),
    )
    assert fit_p_value([tuple(f[:2].tolist()) for f in found], law) > 1e-3


@pytest.mark.parametrize("weighted", [False, True])
def test_rounds_and_kernel_draw_the_same_radii_and_spacing(weighted):
    # The two ways of batched Poisson-disk sampling share one law: over 300 samples of a
    # wavy frame with holes, the final radii and the coverage distances agree in
    # distribution (means within 4 standard errors of their difference; the radius takes
    # few values, so its law is also compared cell by cell).
    depth, _ = wavy(36, 48, 7)
    weights = torch.from_numpy(
        np.random.default_rng(3).random(depth.shape) ** 2 * (depth > 0)
        if weighted
        else (depth > 0).astype(np.float64)
    )
    batch = weights.expand(300, *depth.shape).contiguous()
    by_rounds = spatial.poisson_disk_draws(batch, 40, torch.Generator().manual_seed(1), parallel=True)
    by_kernel = spatial.poisson_disk_draws(batch, 40, torch.Generator().manual_seed(2), parallel=False)
    valid = depth > 0

    def summary(result):
        indices, radius = result
        coverage = [coverage_distance(valid, *np.divmod(row.numpy(), depth.shape[1])) for row in indices]
        return radius.numpy(), np.array(coverage)

    (r_a, c_a), (r_b, c_b) = summary(by_rounds), summary(by_kernel)
    for a, b in ((r_a, r_b), (c_a, c_b)):
        se = math.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size)
        assert abs(a.mean() - b.mean()) < 4 * se + 1e-12
    values = sorted(set(np.round(r_a**2, 9)) | set(np.round(r_b**2, 9)))
    table = np.array([[np.sum(np.round(r**2, 9) == v) for v in values] for r in (r_a, r_b)])
    table = table[:, table.sum(axis=0) >= 10]
    if table.shape[1] > 1:
        assert stats.chi2_contingency(table).pvalue > 1e-3


def test_weighted_poisson_disk_prefers_reliable_pixels():
    h, w, k = 30, 60, 60
    weights = torch.from_numpy(np.random.default_rng(5).random((h, w)) ** 3 + 0.01)
    weighted, _ = spatial.poisson_disk_draws(
        weights.expand(40, h, w), k, torch.Generator().manual_seed(1), parallel=True
    )
    plain, _ = spatial.poisson_disk_draws(
        torch.ones(40, h, w), k, torch.Generator().manual_seed(1), parallel=True
    )
    flat = weights.flatten()
    assert float(flat[weighted].mean()) > 1.8 * float(flat[plain].mean())


# ----------------------------------------------------------------------------- stratified
@pytest.mark.parametrize("k", [2, 3])
def test_weighted_stratified_draws_each_cell_by_reliability(k):
    # As the NumPy sampler's test: K cells of the 2×3 plane, one pixel each, ∝ cos θ inside it.
    weights = tilted_plane(2, 3)[2]
    row_edges, col_edges = stratified_grid((2, 3), k)
    cells = cell_of(*np.divmod(np.arange(6), 3), row_edges, col_edges)
    members = [np.flatnonzero(cells == c) for c in range(cells.max() + 1)]
    law = {
        tuple(sorted(pick)): math.prod(weights.flat[i] / weights.flat[m].sum() for i, m in zip(pick, members))
        for pick in itertools.product(*members)
    }
    drawn = spatial.stratified_draws(
        torch.from_numpy(weights).expand(3000, 2, 3), k, torch.Generator().manual_seed(3), parallel=True
    )
    assert fit_p_value([tuple(sorted(row)) for row in drawn.tolist()], law) > 1e-3


def test_stratified_quotas_hand_over_from_empty_cells_at_random():
    # 12 samples over a 3×4 grid whose first row of cells is empty: 8 open cells share them,
    # 1 or 2 each; which cells get 2 is uniform (each of the 8 with probability 4/8).
    h, w, k = 30, 40, 12
    row_edges, col_edges = stratified_grid((h, w), k)
    depth = torch.ones(2000, h, w)
    depth[:, row_edges[0] : row_edges[1], :] = 0
    drawn = spatial.stratified_draws(depth, k, torch.Generator().manual_seed(4), parallel=True).numpy()
    n_cells = (row_edges.size - 1) * (col_edges.size - 1)
    per_cell = np.stack(
        [np.bincount(cell_of(*np.divmod(row, w), row_edges, col_edges), minlength=n_cells) for row in drawn]
    )
    first_row = col_edges.size - 1
    assert (per_cell[:, :first_row] == 0).all()
    shares = per_cell[:, first_row:]
    assert set(np.unique(shares)) == {1, 2} and (shares.sum(axis=1) == k).all()
    doubled = (shares == 2).mean(axis=0)
    assert np.abs(doubled - 0.5).max() < 5 * math.sqrt(0.25 / 2000)


def test_allocate_quotas_matches_the_numpy_rule():
    capacity = torch.tensor([[1, 10, 10, 0], [0, 5, 5, 5]])
    quota = spatial.allocate_quotas(capacity, 9, torch.Generator().manual_seed(0))
    assert quota[0].tolist() == [1, 4, 4, 0]
    assert quota[1, 0] == 0 and int(quota[1].sum()) == 9 and set(quota[1, 1:].tolist()) <= {3}
    extra = spatial.allocate_quotas(
        torch.tensor([[0, 5, 5, 5]]).expand(3000, 4), 4, torch.Generator().manual_seed(1)
    )
    assert (extra.sum(dim=1) == 4).all() and (extra[:, 0] == 0).all()
    share = (extra[:, 1:] == 2).double().mean(dim=0).numpy()
    assert np.abs(share - 1 / 3).max() < 5 * math.sqrt((1 / 3) * (2 / 3) / 3000)
