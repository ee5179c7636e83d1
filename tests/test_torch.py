"""The batched torch path (geosparse.torch) against the NumPy path and the sampling contract."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import geosparse as gs
from geosparse.errors import (
    ConfigError,
    InvalidDepthError,
    NotEnoughPixelsError,
    ShapeMismatchError,
    UnknownNameError,
)
from geosparse.geometry import DEGENERACY_RATIO
from geosparse.io import load_depth

torch = pytest.importorskip("torch")
gt = pytest.importorskip("geosparse.torch")

SRC = Path(__file__).resolve().parents[1] / "src"
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"

DEVICES = [
    "cpu",
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")),
]


# ----------------------------------------------------------------------------- scenes
def plane_depth(height, width, intr, normal, offset):
    """Depth of the plane nᵀp = offset seen through every pixel ray (z = offset / nᵀr)."""
    xn = (np.arange(width) - intr.cx) / intr.fx
    yn = (np.arange(height) - intr.cy) / intr.fy
    dot = normal[0] * xn[None, :] + normal[1] * yn[:, None] + normal[2]
    return (offset / dot).astype(np.float32)


def scene(seed, height=48, width=64):
    """Two tilted planes meeting at a depth step, a noisy patch, random holes and a single
    valid row on a plane (collinear points: the degeneracy rule must reject those windows)."""
    rng = np.random.default_rng(seed)
    intr = gs.Intrinsics(
        rng.uniform(40, 90),
        rng.uniform(40, 90),
        width / 2 + rng.uniform(-3, 3),
        height / 2 + rng.uniform(-3, 3),
    )
    tilt = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), -1.0])
    left = plane_depth(height, width, intr, tilt, -rng.uniform(1.0, 3.0))
    tilt = np.array([rng.uniform(-0.9, 0.9), 0.2, -1.0])
    right = plane_depth(height, width, intr, tilt, -rng.uniform(2.0, 5.0))
    split = int(rng.integers(width // 3, 2 * width // 3))
    depth = np.where(np.arange(width)[None, :] < split, left, right)
    noisy = slice(0, height // 3), slice(split, width)
    depth[noisy] *= 1 + 0.01 * rng.standard_normal(depth[noisy].shape).astype(np.float32)
    depth[rng.random(depth.shape) < 0.1] = 0
    band = slice(height - 8, height - 1)
    depth[band, :split] = 0
    depth[height - 5, 2:split] = left[height - 5, 2:split]
    return depth.astype(np.float32), intr


def batch_of(scenes, device="cpu"):
    depth = torch.from_numpy(np.stack([d for d, _ in scenes])).to(device)
    return depth, [intr for _, intr in scenes]


def angle(a, b):
    """Angle in radians between unit vectors (..., 3), accurate near 0."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.abs((a * b).sum(-1)))


def window_eigenvalues(depth, intr, window):
    """(H, W, 3) ascending eigenvalues of every window's covariance, float64, computed the
    careful way: from the window's own points, centred on their mean (no running sums)."""
    points = gs.backproject(depth, intr).astype(np.float64)
    valid = depth > 0
    half = window // 2
    height, width = depth.shape
    padded_points = np.pad(points, ((half, half), (half, half), (0, 0)))
    padded_valid = np.pad(valid, half).astype(np.float64)
    offsets = list(itertools.product(range(window), repeat=2))
    p = np.stack([padded_points[dv : dv + height, du : du + width] for dv, du in offsets])
    w = np.stack([padded_valid[dv : dv + height, du : du + width] for dv, du in offsets])[..., None]
    n = np.maximum(w.sum(0), 1)
    q = (p - (w * p).sum(0) / n) * w
    cov = np.einsum("khwi,khwj->hwij", q, q) / n[..., None]
    return np.linalg.eigvalsh(cov)


def undecidable_degeneracy(depth, intr, window, min_points):
    """(H, W) bool: pixels where float64 arithmetic cannot decide λ2 ≤ DEGENERACY_RATIO·λ3.

    Box-filter moments are differences of running sums of (p − mean)(p − mean)ᵀ over the
    image, each off by up to ε·(H + W)·S with S = Σ‖p − mean‖², so an n-point window's
    covariance is known to δ = ε·(H + W)·S / n, and λ2 (from the quadratic after λ1) to a
    few δ plus a few ε·λ3. Where λ2 is within that of the threshold, the rule compares
    rounding noise and either answer is accepted. With DEGENERACY_RATIO = 1e-9 far above ε,
    only windows of (nearly) collinear points come that close: the scenes' single valid
    rows on a plane, whose exact λ2/λ3 is below 1e-11.
    """
    lam = window_eigenvalues(depth, intr, window)
    points = gs.backproject(depth, intr).astype(np.float64)
    valid = depth > 0
    spread = ((points[valid] - points[valid].mean(0)) ** 2).sum() if valid.any() else 0.0
    counts = np.zeros(depth.shape)
    half = window // 2
    padded = np.pad(valid, half)
    for dv, du in itertools.product(range(window), repeat=2):
        counts += padded[dv : dv + depth.shape[0], du : du + depth.shape[1]]
    eps = np.finfo(np.float64).eps
    delta = eps * sum(depth.shape) * spread / np.maximum(counts, 1)
    near = np.abs(lam[..., 1] - DEGENERACY_RATIO * lam[..., 2]) <= 4 * (delta + eps * lam[..., 2])
    return near & valid & (counts >= min_points)


def assert_matches_numpy(depth, intrinsics, window=5, min_points=5, device="cpu"):
    """Same validity (except where the degeneracy rule is undecidable, see above), the same
    camera-facing normals to 1e-5 rad and the same curvature, image by image."""
    batch = torch.from_numpy(np.stack(depth)).to(device)
    out = gt.estimate_normals(batch, intrinsics, window=window, min_points=min_points)
    for i, (d, intr) in enumerate(zip(depth, intrinsics, strict=True)):
        ref = gs.estimate_normals(d, intr, window=window, min_points=min_points)
        valid = out.valid[i].cpu().numpy()
        undecidable = undecidable_degeneracy(d, intr, window, min_points)
        np.testing.assert_array_equal(valid[~undecidable], ref.valid[~undecidable])
        both = valid & ref.valid & ~undecidable
        normals = out.normals[i].permute(1, 2, 0).cpu().numpy()
        assert angle(normals, ref.normals)[both].max(initial=0) < 1e-5
        # same orientation (facing the camera), not just the same line
        assert ((normals * ref.normals).sum(-1)[both] > 0).all()
        assert not normals[~valid].any()
        curvature = out.curvature[i].cpu().numpy()
        np.testing.assert_allclose(curvature[both], ref.curvature[both], atol=1e-6)
        assert not curvature[~valid].any()
        np.testing.assert_allclose(out.points[i].permute(1, 2, 0).cpu().numpy(), ref.points, rtol=1e-7)


# ----------------------------------------------------------------------------- import
def test_importing_geosparse_does_not_import_torch():
    code = "import sys, geosparse, geosparse.cli; assert 'torch' not in sys.modules, 'torch was imported'"
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


# ----------------------------------------------------------------------------- normals
@pytest.mark.parametrize("device", DEVICES)
def test_normals_match_numpy_path(device):
    scenes = [scene(seed) for seed in range(4)]
    assert_matches_numpy([d for d, _ in scenes], [i for _, i in scenes], device=device)


@pytest.mark.parametrize(("window", "min_points"), [(3, 3), (7, 5), (5, 20)])
def test_normals_match_numpy_path_other_windows(window, min_points):
    scenes = [scene(seed + 10) for seed in range(2)]
    assert_matches_numpy([d for d, _ in scenes], [i for _, i in scenes], window, min_points)


def test_scene_exercises_every_rejection_rule():
    """The agreement tests mean something only if the scenes hit each invalidity rule."""
    depth, intr = scene(0)
    ref = gs.estimate_normals(depth, intr)
    valid = depth > 0
    counts = np.zeros_like(depth)
    padded = np.pad(valid, 2)
    for dv, du in itertools.product(range(5), range(5)):
        counts += padded[dv : dv + depth.shape[0], du : du + depth.shape[1]]
    assert (~valid & (counts >= 5)).any()  # invalid centre
    assert (valid & (counts < 5)).any()  # too few neighbours
    degenerate = valid & (counts >= 5) & ~ref.valid
    assert degenerate.any()  # the single valid row: collinear points
    # the windows exempt from the validity comparison are the collinear ones: those of the
    # single valid row and of the last row, whose window rows above are all holes
    undecidable = undecidable_degeneracy(depth, intr, 5, 5)
    rows = [depth.shape[0] - 5, depth.shape[0] - 1]
    assert undecidable[rows].sum() > 10 and not np.delete(undecidable, rows, axis=0).any()
    lam = window_eigenvalues(depth, intr, 5)[undecidable]
    assert (lam[:, 1] < 1e-2 * DEGENERACY_RATIO * lam[:, 2]).all()


def test_collinear_windows_get_no_normal_in_either_path():
    """A row of points on a plane is a line (exact λ2/λ3 below 1e-11, from the float32
    rounding of the depth): the degeneracy rule rejects every such window in both paths."""
    intr = gs.Intrinsics(50, 50, 16, 12)
    depth = np.zeros((24, 32), np.float32)
    depth[12] = plane_depth(24, 32, intr, np.array([0.3, -0.2, -1.0]), -2.0)[12]
    lam = window_eigenvalues(depth, intr, 5)[12, 2:-2]
    assert (lam[:, 1] < 1e-2 * DEGENERACY_RATIO * lam[:, 2]).all()
    assert not gt.estimate_normals(torch.from_numpy(depth)[None], intr).valid.any()
    assert not gs.estimate_normals(depth, intr).valid.any()
    # why the torch path computes in float64: float32 cannot even represent the ratio test
    assert DEGENERACY_RATIO < np.finfo(np.float32).eps


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    height=st.integers(3, 14),
    width=st.integers(3, 14),
    hole_fraction=st.floats(0.0, 0.8),
)
def test_normals_match_numpy_path_on_random_maps(seed, height, width, hole_fraction):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.5, 4.0, (height, width)).astype(np.float32)
    if rng.random() < 0.5:  # smooth, so that some windows are nearly planar
        depth = np.cumsum(np.cumsum(depth * 0.01, 0), 1).astype(np.float32) + 1
    depth[rng.random(depth.shape) < hole_fraction] = 0
    intr = gs.Intrinsics(
        rng.uniform(5, 100), rng.uniform(5, 100), rng.uniform(0, width), rng.uniform(0, height)
    )
    assert_matches_numpy([depth], [intr])


def test_normals_match_numpy_path_on_real_frame():
    path = DATA / "tum" / "depth.png"
    if not path.exists():
        pytest.skip(f"real RGB-D frames not found at {DATA}")
    depth = load_depth(path, scale=5000)[200:320, 240:400]
    intr = gs.Intrinsics(525, 525, 319.5 - 240, 239.5 - 200)
    assert_matches_numpy([depth, depth[::-1].copy()], [intr, intr])


def test_intrinsics_forms_agree():
    scenes = [scene(seed) for seed in range(3)]
    depth, intrinsics = batch_of(scenes)
    table = torch.tensor([[i.fx, i.fy, i.cx, i.cy] for i in intrinsics], dtype=torch.float64)
    a = gt.estimate_normals(depth, intrinsics)
    b = gt.estimate_normals(depth, table)
    assert torch.equal(a.normals, b.normals) and torch.equal(a.valid, b.valid)
    shared = gt.estimate_normals(depth, intrinsics[0])
    assert torch.equal(shared.normals, gt.estimate_normals(depth, [intrinsics[0]] * 3).normals)


def test_nonfinite_depth_is_missing_for_normals():
    depth, intr = scene(1)
    holes = depth.copy()
    holes[5, 5] = np.nan
    holes[6, 9] = np.inf
    zeros = np.where(np.isfinite(holes), holes, 0).astype(np.float32)
    a = gt.estimate_normals(torch.from_numpy(holes)[None], intr)
    b = gt.estimate_normals(torch.from_numpy(zeros)[None], intr)
    assert torch.equal(a.valid, b.valid) and torch.equal(a.normals, b.normals)


@pytest.mark.parametrize(
    ("depth", "intrinsics", "error"),
    [
        (torch.ones(4, 5), gs.Intrinsics(5, 5, 2, 2), InvalidDepthError),
        (-torch.ones(1, 4, 5), gs.Intrinsics(5, 5, 2, 2), InvalidDepthError),
        (torch.ones(1, 4, 5, dtype=torch.int32), gs.Intrinsics(5, 5, 2, 2), InvalidDepthError),
        (np.ones((1, 4, 5), np.float32), gs.Intrinsics(5, 5, 2, 2), InvalidDepthError),
        (torch.ones(2, 4, 5), [gs.Intrinsics(5, 5, 2, 2)] * 3, ShapeMismatchError),
        (torch.ones(2, 4, 5), torch.ones(3, 4), ShapeMismatchError),
        (torch.ones(1, 4, 5), torch.tensor([[0.0, 5, 2, 2]]), gs.IntrinsicsError),
        (torch.ones(1, 4, 5), gs.Intrinsics(5, 5, 2, 2, width=8, height=6), gs.IntrinsicsError),
    ],
)
def test_bad_inputs_raise(depth, intrinsics, error):
    with pytest.raises(error):
        gt.estimate_normals(depth, intrinsics)


@pytest.mark.parametrize("window", [4, 1, 2.5])
def test_bad_window_raises(window):
    with pytest.raises(ConfigError):
        gt.estimate_normals(torch.ones(1, 8, 8), gs.Intrinsics(5, 5, 4, 4), window=window)


# ----------------------------------------------------------------------------- reliability
@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("beta", [1.0, 2.0, 5.0])
def test_reliability_matches_numpy_path(device, beta):
    scenes = [scene(seed + 20) for seed in range(3)]
    depth, intrinsics = batch_of(scenes, device)
    score = gt.reliability(depth, intrinsics, beta=beta).cpu().numpy()
    assert score.dtype == np.float32
    for i, (d, intr) in enumerate(scenes):
        np.testing.assert_allclose(score[i], gs.reliability(d, intr, beta=beta), rtol=0, atol=1e-5)


def test_reliability_needs_intrinsics_and_valid_beta():
    depth, intr = scene(0)
    with pytest.raises(ConfigError):
        gt.reliability(torch.from_numpy(depth)[None])
    with pytest.raises(ConfigError):
        gt.reliability(torch.from_numpy(depth)[None], intr, beta=0.5)


# ----------------------------------------------------------------------------- sampling
@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("sampler", ["geometry", "uniform"])
def test_sampling_contract_per_sample(device, sampler):
    scenes = [scene(seed + 30) for seed in range(4)]
    depth, intrinsics = batch_of(scenes, device)
    generator = torch.Generator(device=device).manual_seed(7)
    drawn = gt.sample(depth, 300, sampler=sampler, intrinsics=intrinsics, generator=generator)
    assert drawn.indices.shape == (4, 300) and drawn.k == 300
    weights = gs.reliability if sampler == "geometry" else (lambda d, _: (d > 0).astype(np.float32))
    for i, (d, intr) in enumerate(scenes):
        flat = drawn.indices[i].cpu().numpy()
        assert np.unique(flat).size == 300
        allowed = weights(d, intr).ravel() > 0
        assert allowed[flat].all()
        expected = np.zeros_like(d)
        expected.flat[flat] = d.flat[flat]
        np.testing.assert_array_equal(drawn.depth[i].cpu().numpy(), expected)
        np.testing.assert_array_equal(drawn.mask[i].cpu().numpy(), expected > 0)
        rows, cols = drawn.rows[i].cpu().numpy(), drawn.cols[i].cpu().numpy()
        np.testing.assert_array_equal(rows * d.shape[1] + cols, flat)
        np.testing.assert_array_equal(drawn.values[i].cpu().numpy(), d.flat[flat])
    if sampler == "geometry":
        expected_weights = np.stack([gs.reliability(d, intr) for d, intr in scenes])
        np.testing.assert_allclose(drawn.weights.cpu().numpy(), expected_weights, atol=1e-5)
    else:
        assert drawn.weights is None


@pytest.mark.parametrize("device", DEVICES)
def test_sampling_is_deterministic_for_a_generator_seed(device):
    depth, intrinsics = batch_of([scene(seed) for seed in range(3)], device)

    def draw(seed):
        generator = torch.Generator(device=device).manual_seed(seed)
        return gt.sample(depth, 100, intrinsics=intrinsics, generator=generator).indices

    assert torch.equal(draw(3), draw(3))
    assert not torch.equal(draw(3), draw(4))


def test_draws_follow_successive_weighted_draws():
    """First and second draws of Efraimidis–Spirakis keys match the exact probabilities of
    two successive draws without replacement ∝ w (computed by enumeration)."""
    w = np.array([1.0, 2.0, 3.0, 0.0, 4.0])
    rows = 40000
    generator = torch.Generator().manual_seed(0)
    weights = torch.tensor(w, dtype=torch.float32).expand(rows, -1).contiguous()
    drawn = gt.weighted_without_replacement(weights, 2, generator).numpy()
    assert (drawn != 3).all()
    pairs = np.zeros((5, 5))
    np.add.at(pairs, (drawn[:, 0], drawn[:, 1]), 1)
    total = w.sum()
    for a, b in itertools.permutations(range(5), 2):
        p = w[a] / total * w[b] / (total - w[a])
        sigma = np.sqrt(p * (1 - p) / rows)
        assert abs(pairs[a, b] / rows - p) <= 5 * sigma + 1e-12, (a, b)


def test_zero_weight_is_never_drawn_even_when_k_takes_all_positive():
    weights = torch.tensor([[0.0, 1e-30, 0.5, 0.0, 2.0], [1.0, 0.0, 0.0, 1.0, 1.0]])
    drawn = gt.weighted_without_replacement(weights, 3, torch.Generator().manual_seed(1))
    assert {tuple(sorted(row)) for row in drawn.tolist()} == {(1, 2, 4), (0, 3, 4)}


def test_too_many_samples_raise():
    depth, intr = scene(0)
    batch = torch.from_numpy(np.stack([depth, np.zeros_like(depth)]))
    batch[1, :2, :3] = 1.0
    with pytest.raises(NotEnoughPixelsError, match="sample 1"):
        gt.sample(batch, 7, sampler="uniform")
    assert gt.sample(batch, 6, sampler="uniform").k == 6
    available = int((gt.reliability(batch[:1], intr) > 0).sum())
    with pytest.raises(NotEnoughPixelsError):
        gt.sample(batch[:1], available + 1, sampler="geometry", intrinsics=intr)
    assert gt.sample(batch[:1], available, sampler="geometry", intrinsics=intr).mask.sum() == available


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"k": 0}, ConfigError),
        ({"k": 2.5}, ConfigError),
        ({"k": 5, "sampler": "radius"}, UnknownNameError),
        ({"k": 5, "sampler": "geometry"}, ConfigError),  # no intrinsics
    ],
)
def test_bad_sampling_options_raise(kwargs, error):
    with pytest.raises(error):
        gt.sample(torch.ones(1, 8, 8), **kwargs)
