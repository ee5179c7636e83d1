"""The ``active`` sampler: rounds, the spaced greedy choice, uncertainty from a backend or an
ensemble, seeds, allow_fewer, errors, and the places it runs (CLI, evaluate, sample-dataset,
torch transform)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geosparse import ConfigError, NotEnoughPixelsError, UnknownNameError, sample
from geosparse.active import default_spacing, ensemble_members, round_quotas, spaced_greedy, uncertainty_map
from geosparse.cli import main
from geosparse.completion import Completion
from geosparse.samplers import check_sampler_spec

from .conftest import small_intrinsics

H, W = 48, 64
ENSEMBLE = "active:backend=linear+nearest"


def scene(seed: int = 0):
    """A tilted floor with a box in front of it: depth with a discontinuity, a textured image."""
    rows, cols = np.mgrid[0:H, 0:W]
    depth = (2.0 + 0.02 * rows + 0.01 * cols).astype(np.float32)
    box = (rows > 15) & (rows < 35) & (cols > 20) & (cols < 45)
    depth[box] = 1.2
    rgb = np.random.default_rng(seed).integers(0, 255, (H, W, 3), dtype=np.uint8)
    rgb[box] = (200, 30, 30)
    return depth, rgb, small_intrinsics(W, H)


class RampUncertainty:
    """A backend whose completion is the nearest-free constant 1 m and whose 68 % half-width is
    the column index: the most uncertain pixels are the rightmost."""

    name = "ramp"

    def __init__(self):
        self.calls = []

    def complete(self, rgb, sparse, intrinsics=None):
        return np.ones(sparse.shape, np.float32)

    def complete_with_uncertainty(self, rgb, sparse, intrinsics=None):
        self.calls.append(int(np.count_nonzero(sparse)))
        ramp = np.broadcast_to(np.arange(sparse.shape[1], dtype=np.float32), sparse.shape).copy()
        return Completion(self.complete(rgb, sparse), ramp, 2 * ramp)


class Constant:
    def __init__(self, value):
        self.name, self.value = f"constant {value}", value

    def complete(self, rgb, sparse, intrinsics=None):
        return np.full(sparse.shape, self.value, np.float32)


# ----------------------------------------------------------------------------- parts
@given(st.integers(1, 2000), st.integers(1, 12))
def test_round_quotas_split_k_evenly_larger_first(k, rounds):
    quotas = round_quotas(k, rounds)
    assert sum(quotas) == k and len(quotas) == min(k, rounds)
    assert max(quotas) - min(quotas) <= 1 and quotas == sorted(quotas, reverse=True)


def test_default_spacing_is_two_and_a_half_poisson_disk_bounds():
    n, k = 76800, 200
    assert default_spacing(n, k) == pytest.approx(2.5 * (math.sqrt(n / (math.pi * k)) - math.sqrt(0.5)))


def _reference_greedy(score, drawable, chosen, quota, spacing, rng):
    """Slow and obvious: candidates sorted by (−score, a random key), each taken if its distance
    to every point so far is ≥ the spacing; the spacing halves (below 1: none) until the quota."""
    height, width = score.shape
    free = [i for i in range(score.size) if drawable.ravel()[i] and i not in set(chosen.tolist())]
    keys = rng.random(len(free))
    order = sorted(range(len(free)), key=lambda j: (-score.ravel()[free[j]], keys[j]))
    order = [free[j] for j in order]
    points = [divmod(int(c), width) for c in chosen]
    taken = []
    radius = spacing
    while len(taken) < quota:
        for p in order:
            if len(taken) == quota:
                break
            if p in taken:
                continue
            r, c = divmod(p, width)
            if radius >= 1 and any((r - a) ** 2 + (c - b) ** 2 < radius * radius for a, b in points):
                continue
            taken.append(p)
            points.append((r, c))
        radius = radius / 2 if radius >= 1 else 0
    return np.array(taken)


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**31),
    st.integers(1, 60),
    st.floats(0, 9),
    st.integers(0, 5),
    st.booleans(),
)
def test_spaced_greedy_matches_a_slow_reference(seed, quota, spacing, n_chosen, ties):
    rng = np.random.default_rng(seed)
    shape = (17, 23)
    score = rng.integers(0, 4, shape).astype(np.float32) if ties else rng.random(shape).astype(np.float32)
    drawable = rng.random(shape) < 0.8
    chosen = rng.choice(np.flatnonzero(drawable), size=min(n_chosen, int(drawable.sum())), replace=False)
    quota = min(quota, int(drawable.sum()) - chosen.size)
    got = spaced_greedy(score, drawable, chosen, quota, spacing, np.random.default_rng(seed + 1))
    expected = _reference_greedy(score, drawable, chosen, quota, spacing, np.random.default_rng(seed + 1))
    np.testing.assert_array_equal(got, expected)


def test_spaced_greedy_keeps_the_spacing_when_there_is_room():
    rng = np.random.default_rng(0)
    score = rng.random((60, 80)).astype(np.float32)
    drawable = np.ones(score.shape, bool)
    chosen = np.array([0, 4000], dtype=np.int64)
    taken = spaced_greedy(score, drawable, chosen, 20, 6.0, rng)
    points = np.array(np.divmod(np.concatenate([chosen, taken]), 80)).T
    distance = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    assert distance[~np.eye(len(points), dtype=bool)].min() >= 6.0
    assert not set(taken) & set(chosen)


def test_spaced_greedy_without_spacing_takes_the_top_scores():
    score = np.arange(100, dtype=np.float32).reshape(10, 10)
    taken = spaced_greedy(score, np.ones((10, 10), bool), np.array([99]), 5, 0.0, np.random.default_rng(0))
    np.testing.assert_array_equal(taken, [98, 97, 96, 95, 94])


def test_uncertainty_of_an_ensemble_is_the_spread_of_its_members():
    depth, rgb, intr = scene()
    sparse = np.where(np.arange(depth.size).reshape(depth.shape) % 50 == 0, depth, 0).astype(np.float32)
    spread = uncertainty_map((Constant(1.0), Constant(3.0)), rgb, sparse, intr)
    np.testing.assert_allclose(spread, 1.0)  # population std of {1, 3}
    spread = uncertainty_map((Constant(1.0), Constant(2.0), Constant(6.0)), rgb, sparse, intr)
    np.testing.assert_allclose(spread, np.std([1.0, 2.0, 6.0]), rtol=1e-6)


def test_ensemble_members_are_checked():
    assert ensemble_members("linear+nearest") == ("linear", "nearest")
    assert ensemble_members("learned", checkpoint="x.safetensors") == ("learned:checkpoint=x.safetensors",)
    with pytest.raises(UnknownNameError, match="nope"):
        ensemble_members("linear+nope")
    with pytest.raises(ConfigError, match="twice"):
        ensemble_members("linear+linear")
    with pytest.raises(ConfigError, match="empty member"):
        ensemble_members("linear+")
    with pytest.raises(ConfigError, match="learned backend"):
        ensemble_members("linear", threads=2)


# ----------------------------------------------------------------------------- the sampler
def test_later_rounds_go_where_the_backend_is_least_sure():
    depth, rgb, intr = scene()
    ramp = RampUncertainty()
    drawn = sample(
        depth, 40, sampler="active", backend=ramp, rounds=4, weight="uniform", spacing=3, rgb=rgb, seed=1
    )
    assert drawn.k == 40 and len(set(zip(drawn.rows, drawn.cols))) == 40
    assert ramp.calls == [10, 20, 30]  # one completion per round after the first, with the points so far
    first = sample(depth, 10, sampler="poisson-disk", seed=1)
    np.testing.assert_array_equal(drawn.cols[:10], first.cols)  # round 1: Poisson-disk's own draw
    np.testing.assert_array_equal(drawn.rows[:10], first.rows)
    # rounds 2-4 take the rightmost columns, 3 px apart (the ramp is the uncertainty)
    assert (drawn.cols[10:] >= W - 12).all(), drawn.cols[10:]


def test_reliability_multiplies_the_uncertainty():
    depth, rgb, intr = scene()
    drawn = sample(
        depth, 30, sampler="active", backend=RampUncertainty(), spacing=0, rgb=rgb, intrinsics=intr, seed=0
    )
    score = drawn.weights * np.arange(W)[None, :]  # reliability × the ramp's uncertainty
    free = score > 0
    free[drawn.rows[:8], drawn.cols[:8]] = False  # round 1 (8 of 30) is the coverage draw
    later = np.zeros_like(free)
    later[drawn.rows[8:], drawn.cols[8:]] = True
    # without spacing, rounds 2-4 are the 22 highest scores among the pixels still free
    assert later.sum() == 22 and score[later].min() >= score[free & ~later].max()


def test_one_round_is_poisson_disk():
    depth, _, _ = scene()
    a = sample(depth, 50, sampler="active:rounds=1,weight=uniform", seed=4)
    b = sample(depth, 50, sampler="poisson-disk", seed=4)
    np.testing.assert_array_equal(a.depth, b.depth)


def test_same_seed_same_draw_other_seed_other_draw():
    depth, rgb, intr = scene()
    draws = [sample(depth, 60, sampler=ENSEMBLE, intrinsics=intr, rgb=rgb, seed=s) for s in (5, 5, 6)]
    np.testing.assert_array_equal(draws[0].rows, draws[1].rows)
    np.testing.assert_array_equal(draws[0].cols, draws[1].cols)
    assert set(zip(draws[0].rows, draws[0].cols)) != set(zip(draws[2].rows, draws[2].cols))
    assert draws[0].k == 60 and (draws[0].values == depth[draws[0].rows, draws[0].cols]).all()


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:learned. a 64x48 frame")
def test_learned_backend_draws_reproducibly():
    pytest.importorskip("torch")
    depth, rgb, intr = scene()
    a = sample(depth, 40, sampler="active", intrinsics=intr, rgb=rgb, seed=2)
    b = sample(
        depth, 40, sampler="active:backend=learned,rounds=4,weight=geometry", intrinsics=intr, rgb=rgb, seed=2
    )
    np.testing.assert_array_equal(a.depth, b.depth)
    assert a.k == 40 and len(set(zip(a.rows, a.cols))) == 40


def test_allow_fewer_and_not_enough_pixels():
    depth, rgb, intr = scene()
    sparse_depth = np.zeros_like(depth)
    sparse_depth[::8, ::8] = depth[::8, ::8]
    n = int(np.count_nonzero(sparse_depth))
    with pytest.raises(NotEnoughPixelsError, match="allow_fewer"):
        sample(sparse_depth, n + 1, sampler=ENSEMBLE + ",weight=uniform", rgb=rgb, seed=0)
    drawn = sample(
        sparse_depth, n + 1, sampler=ENSEMBLE + ",weight=uniform", rgb=rgb, seed=0, allow_fewer=True
    )
    assert drawn.k == n and (drawn.values > 0).all()


def test_errors_say_what_to_do():
    depth, rgb, intr = scene()
    with pytest.raises(ConfigError, match="rgb"):
        sample(depth, 20, sampler=ENSEMBLE, intrinsics=intr, seed=0)
    with pytest.raises(ConfigError, match="no uncertainty"):
        sample(depth, 20, sampler="active:backend=linear", intrinsics=intr, rgb=rgb, seed=0)
    with pytest.raises(ConfigError, match="only apply with weight=geometry"):
        sample(depth, 20, sampler=ENSEMBLE + ",weight=uniform,beta=2", rgb=rgb, seed=0)
    with pytest.raises(ConfigError, match="intrinsics"):
        sample(depth, 20, sampler=ENSEMBLE, rgb=rgb, seed=0)
    for bad in ("active:rounds=0", "active:spacing=-1", "active:wat=1", "active:weight=edges"):
        with pytest.raises(ConfigError):
            check_sampler_spec(bad)


# ----------------------------------------------------------------------------- where it runs
def test_cli_sample_with_active(tmp_path, capsys):
    depth, rgb, intr = scene()
    from PIL import Image

    np.save(tmp_path / "depth.npy", depth)
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    common = [
        "sample",
        "--depth",
        tmp_path / "depth.npy",
        "--intrinsics",
        f"{intr.fx},{intr.fy},{intr.cx},{intr.cy}",
    ]
    common += ["-k", "30", "--sampler", ENSEMBLE, "--seed", "3"]
    assert main([str(a) for a in common + ["--out", tmp_path / "none.npy"]]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and "rgb" in err and not (tmp_path / "none.npy").exists()
    out = tmp_path / "sparse.npy"
    assert main([str(a) for a in common + ["--rgb", tmp_path / "rgb.png", "--out", out]]) == 0
    expected = sample(depth, 30, sampler=ENSEMBLE, intrinsics=intr, rgb=rgb, seed=3)
    np.testing.assert_array_equal(np.load(out), expected.depth)


def test_torch_transform_with_active():
    torch = pytest.importorskip("torch")
    from geosparse.torch import SparseDepthTransform

    depth, rgb, intr = scene()
    transform = SparseDepthTransform(25, ENSEMBLE, seed=0)
    item = {
        "depth": torch.from_numpy(depth),
        "rgb": torch.from_numpy(rgb).permute(2, 0, 1),
        "intrinsics": intr,
        "index": 3,
    }
    a, b = transform(dict(item)), transform(dict(item))
    assert int((a["sparse"] > 0).sum()) == 25
    assert torch.equal(a["sparse"], b["sparse"])


def test_evaluate_and_sample_dataset_with_active(tmp_path):
    from geosparse.evaluation import EvaluationConfig, run_evaluation

    config = EvaluationConfig(
        dataset="synthetic",
        dataset_options={"frames": 2, "seed": 0, "width": 64, "height": 48, "protocol": "gt"},
        ks=(30,),
        samplers=("uniform", ENSEMBLE),
        backends=("linear",),
        seeds=(0,),
        plots=False,
        bootstrap_resamples=200,
        progress=False,
    )
    summary = run_evaluation(config, tmp_path / "eval")
    assert summary.n_failed == 0
    row = summary.row("linear", 30, ENSEMBLE)
    assert row["n_frames"] == 2 and math.isfinite(row["mean_mae"])
    from geosparse.datasets import open_dataset
    from geosparse.evaluation.sample_dataset import SampleDatasetConfig, sample_dataset
    from geosparse.evaluation.units import draw_unit_sample, prepare_frame

    result = sample_dataset(
        SampleDatasetConfig(
            dataset="synthetic",
            dataset_options=config.dataset_options,
            sampler=ENSEMBLE,
            ks=(30,),
            seeds=(0,),
            progress=False,
        ),
        tmp_path / "sparse",
    )
    assert result.n_failed == 0 and result.n_run == 2
    dataset = open_dataset("synthetic", **config.dataset_options)
    frame, normals, _ = prepare_frame(dataset, 1, "depth")
    entry = next(f for f in result.manifest["files"] if f["frame"] == frame.id)
    with np.load(tmp_path / "sparse" / entry["file"]) as npz:
        expected = draw_unit_sample(frame, normals, 30, ENSEMBLE, 0, "depth")
        np.testing.assert_array_equal(npz["depth"], expected.depth)
