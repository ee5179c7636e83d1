"""SparseDepthTransform and FrameDataset: layouts, the transform contract, reproducibility."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import geosparse as gs
from geosparse.datasets import Frame, available_datasets, open_dataset
from geosparse.errors import ConfigError, UnknownNameError

torch = pytest.importorskip("torch")
gt = pytest.importorskip("geosparse.torch")
from torch.utils.data import DataLoader  # noqa: E402

SRC = Path(__file__).resolve().parents[1] / "src"


def make_frames(count=6, height=24, width=32, seed=0, labels=False):
    """Frames of a tilted plane with holes, a distinct plane per frame."""
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(count):
        intr = gs.Intrinsics(30 + i, 31 + i, width / 2, height / 2)
        u = (np.arange(width) - intr.cx) / intr.fx
        v = (np.arange(height) - intr.cy) / intr.fy
        depth = 2.0 / (1 + rng.uniform(-0.4, 0.4) * u[None, :] + rng.uniform(-0.4, 0.4) * v[:, None])
        depth = depth.astype(np.float32)
        depth[rng.random(depth.shape) < 0.15] = 0
        rgb = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
        frames.append(
            Frame(
                id=f"f{i}",
                rgb=rgb,
                depth=depth,
                gt=depth.copy(),
                intrinsics=intr,
                labels=rng.integers(0, 5, (height, width)) if labels else None,
            )
        )
    return frames


def test_frame_dataset_yields_tensors_in_the_usual_layouts():
    frames = make_frames(3, labels=True)
    frames[1].eval_mask = frames[1].depth > 0
    item = gt.FrameDataset(frames)[1]
    assert item["index"] == 1 and item["id"] == "f1"
    assert item["rgb"].shape == (3, 24, 32) and item["rgb"].dtype == torch.float32
    np.testing.assert_allclose(item["rgb"].permute(1, 2, 0).numpy() * 255, frames[1].rgb, atol=1e-4)
    assert item["depth"].shape == (1, 24, 32) and item["depth"].dtype == torch.float32
    np.testing.assert_array_equal(item["depth"][0].numpy(), frames[1].depth)
    np.testing.assert_array_equal(item["gt"][0].numpy(), frames[1].gt)
    intr = frames[1].intrinsics
    assert item["intrinsics"].tolist() == [intr.fx, intr.fy, intr.cx, intr.cy]
    assert item["labels"].dtype == torch.int64 and item["labels"].shape == (24, 32)
    assert item["eval_mask"].shape == (1, 24, 32) and item["eval_mask"].dtype == torch.bool
    assert "eval_mask" not in gt.FrameDataset(frames)[0]
    assert len(gt.FrameDataset(frames)) == 3
    with pytest.raises(IndexError):
        gt.FrameDataset(frames)[3]


def test_transform_adds_sparse_and_leaves_the_rest():
    item = gt.FrameDataset(make_frames(2))[1]
    out = gt.SparseDepthTransform(40, with_mask=True, with_reliability=True)(item)
    assert set(out) == set(item) | {"sparse", "mask", "reliability"}
    for key in item:
        assert out[key] is item[key]
    assert "sparse" not in item
    sparse, depth = out["sparse"], item["depth"]
    assert sparse.shape == depth.shape and sparse.dtype == torch.float32
    drawn = sparse > 0
    assert int(drawn.sum()) == 40
    assert torch.equal(sparse[drawn], depth[drawn])
    assert torch.equal(out["mask"], drawn)
    frame = make_frames(2)[1]
    expected = gs.reliability(frame.depth, frame.intrinsics)
    np.testing.assert_array_equal(out["reliability"][0].numpy(), expected)
    assert (expected[drawn[0].numpy()] > 0).all()


def test_transform_takes_numpy_samples_and_returns_numpy():
    frame = make_frames(1)[0]
    item = {"index": 0, "rgb": frame.rgb, "depth": frame.depth, "intrinsics": frame.intrinsics}
    out = gt.SparseDepthTransform(25, sampler="uniform", with_mask=True)(item)
    assert isinstance(out["sparse"], np.ndarray) and out["sparse"].shape == frame.depth.shape
    assert out["mask"].sum() == 25 and (frame.depth[out["mask"]] > 0).all()


def test_transform_matches_the_numpy_sampler_with_the_documented_stream():
    frame = make_frames(1)[0]
    item = gt.FrameDataset([frame])[0]
    transform = gt.SparseDepthTransform(30, sampler="geometry:beta=3", seed=11)
    transform.set_epoch(4)
    rng = np.random.default_rng(np.random.SeedSequence((11, 4, 0)))
    k = int(rng.integers(30, 30, endpoint=True))
    expected = gs.sample(
        frame.depth, k, sampler="geometry", intrinsics=frame.intrinsics, rng=rng, beta=3
    ).depth
    np.testing.assert_array_equal(transform(item)["sparse"][0].numpy(), expected)


def test_k_range_varies_per_sample_within_bounds():
    dataset = gt.FrameDataset(make_frames(6), gt.SparseDepthTransform((10, 30), seed=3))
    counts = [int((dataset[i]["sparse"] > 0).sum()) for i in range(6)]
    assert all(10 <= c <= 30 for c in counts)
    assert len(set(counts)) > 1


def test_epoch_and_index_choose_the_stream():
    transform = gt.SparseDepthTransform(30, seed=5)
    dataset = gt.FrameDataset(make_frames(2), transform)
    first = dataset[0]["sparse"]
    assert torch.equal(first, dataset[0]["sparse"])
    dataset.set_epoch(1)
    assert transform.epoch == 1
    assert not torch.equal(first, dataset[0]["sparse"])
    dataset.set_epoch(0)
    assert torch.equal(first, dataset[0]["sparse"])
    other_seed = gt.FrameDataset(make_frames(2), gt.SparseDepthTransform(30, seed=6))
    assert not torch.equal(first, other_seed[0]["sparse"])


def collect(loader):
    """{frame id: sparse depth} over a DataLoader's batches."""
    return {
        name: sparse for batch in loader for name, sparse in zip(batch["id"], batch["sparse"], strict=True)
    }


def test_dataloader_results_do_not_depend_on_workers_or_order():
    transform = gt.SparseDepthTransform((20, 40), seed=9)
    dataset = gt.FrameDataset(make_frames(8), transform)
    transform.set_epoch(2)
    serial = collect(DataLoader(dataset, batch_size=2, num_workers=0))
    parallel = collect(DataLoader(dataset, batch_size=2, num_workers=2))
    again = collect(DataLoader(dataset, batch_size=3, num_workers=2, shuffle=True))
    assert serial.keys() == parallel.keys() == again.keys()
    for name in serial:
        assert torch.equal(serial[name], parallel[name])
        assert torch.equal(serial[name], again[name])
    dataset.set_epoch(3)  # reaches the workers: they are re-created for the next iteration
    fresh = collect(DataLoader(dataset, batch_size=2, num_workers=2))
    assert all(not torch.equal(serial[name], fresh[name]) for name in serial)


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"k": 0}, ConfigError),
        ({"k": (5, 2)}, ConfigError),
        ({"k": (1, 2, 3)}, ConfigError),
        ({"k": 1.5}, ConfigError),
        ({"k": 5, "seed": -1}, ConfigError),
        ({"k": 5, "sampler": "nonsense"}, UnknownNameError),
    ],
)
def test_bad_transform_options_raise(kwargs, error):
    with pytest.raises(error):
        gt.SparseDepthTransform(**kwargs)


def test_transform_without_index_raises():
    frame = make_frames(1)[0]
    with pytest.raises(ConfigError, match="index"):
        gt.SparseDepthTransform(5)({"depth": frame.depth, "intrinsics": frame.intrinsics})


def test_transform_passes_unknown_sampler_options_on_as_errors():
    item = gt.FrameDataset(make_frames(1))[0]
    with pytest.raises(ConfigError):
        gt.SparseDepthTransform(5, sampler="uniform", beta=2)(item)


WORKER_AFTER_OPENMP = """
import numba, numpy as np, torch
import geosparse as gs, geosparse.torch as gt
from geosparse.datasets import Frame, available_datasets, open_dataset
gs.estimate_normals(np.ones((8, 8), np.float32), gs.Intrinsics(8, 8, 4, 4))
if numba.threading_layer() != "omp":
    raise SystemExit("no-omp")
frame = Frame("a", np.zeros((8, 8, 3), np.uint8), np.ones((8, 8), np.float32),
              np.ones((8, 8), np.float32), gs.Intrinsics(8, 8, 4, 4))
loader = torch.utils.data.DataLoader(gt.FrameDataset([frame], gt.SparseDepthTransform(3)), num_workers=1)
try:
    list(loader)
except gs.ConfigError as exc:
    print("ConfigError:", exc)
"""


def test_forked_worker_with_inherited_openmp_threads_explains_the_fix():
    """With numba's OpenMP layer forced and started before the fork, the worker raises a
    ConfigError naming the fixes instead of being terminated."""
    env = {**os.environ, "PYTHONPATH": str(SRC), "NUMBA_THREADING_LAYER": "omp"}
    result = subprocess.run(
        [sys.executable, "-c", WORKER_AFTER_OPENMP], env=env, capture_output=True, text=True
    )
    if "no-omp" in result.stderr:
        pytest.skip("numba's OpenMP threading layer is not available here")
    assert "ConfigError:" in result.stdout and "NUMBA_THREADING_LAYER" in result.stdout, result.stderr


def test_reliability_output_follows_the_sampler_options():
    frame = make_frames(1)[0]
    item = gt.FrameDataset([frame])[0]
    with_terms = gt.SparseDepthTransform(20, sampler="geometry:beta=3", curvature=1.0, with_reliability=True)
    expected = gs.reliability(frame.depth, frame.intrinsics, beta=3, curvature=1.0)
    np.testing.assert_array_equal(with_terms(item)["reliability"][0].numpy(), expected)
    uniform = gt.SparseDepthTransform(20, sampler="uniform", with_reliability=True)
    expected = gs.reliability(frame.depth, frame.intrinsics)
    np.testing.assert_array_equal(uniform(item)["reliability"][0].numpy(), expected)


def test_frame_dataset_wraps_the_synthetic_dataset():
    if "synthetic" not in available_datasets():
        pytest.skip("the synthetic dataset is not registered")
    frames = open_dataset("synthetic", frames=2, seed=0, protocol="gt", width=64, height=48)
    dataset = gt.FrameDataset(frames, gt.SparseDepthTransform(50, with_mask=True))
    batch = next(iter(DataLoader(dataset, batch_size=2)))
    assert batch["rgb"].shape == (2, 3, 48, 64) and batch["depth"].shape == (2, 1, 48, 64)
    assert batch["mask"].sum(dim=(1, 2, 3)).tolist() == [50, 50]
    np.testing.assert_array_equal(batch["depth"][1, 0].numpy(), frames[1].depth)
