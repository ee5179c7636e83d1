"""Iterate a 2-worker DataLoader over a geosparse dataset, with and without sparse sampling.

Reports samples per second of three ways to feed a depth-completion network:

1. the plain loader (RGB-D tensors only);
2. the loader with :class:`geosparse.torch.SparseDepthTransform` (the NumPy path in the
   workers, K drawn per sample from a range, reproducible for any number of workers);
3. the plain loader plus the batched :func:`geosparse.torch.sample` on each collated batch
   (on the GPU when there is one).

The frames come from the ``synthetic`` dataset when it is registered; otherwise the script
falls back to frames rendered here from simple analytic planes, and says so.

    python examples/train_loader.py [--frames 32] [--epochs 2] [--k 100 500] [--size 320 240] [--sampler SPEC]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch.utils.data import DataLoader

import geosparse as gs
import geosparse.torch as gt
from geosparse.datasets import Frame, available_datasets, open_dataset


def plane_frames(count: int, seed: int, width: int, height: int) -> list[Frame]:
    """Frames of two tilted planes meeting at a depth step, with a gradient image and holes."""
    rng = np.random.default_rng(seed)
    f = 525.0 * width / 640
    intr = gs.Intrinsics(f, f, (width - 1) / 2, (height - 1) / 2, width, height)
    xn = (np.arange(width) - intr.cx) / intr.fx
    yn = (np.arange(height) - intr.cy) / intr.fy
    frames = []
    for i in range(count):
        planes = [
            rng.uniform(1.5, 4.0)
            / (1 + rng.uniform(-0.5, 0.5) * xn[None, :] + rng.uniform(-0.5, 0.5) * yn[:, None])
            for _ in range(2)
        ]
        step = rng.integers(width // 4, 3 * width // 4)
        depth = np.where(np.arange(width)[None, :] < step, *planes).astype(np.float32)
        gt_depth = depth.copy()
        depth[rng.random(depth.shape) < 0.1] = 0
        shade = np.clip(255 * gt_depth / gt_depth.max(), 0, 255).astype(np.uint8)
        rgb = np.stack([shade, 255 - shade, np.full_like(shade, 128)], axis=2)
        frames.append(Frame(f"plane-{i:03d}", rgb, depth, gt_depth, intr))
    return frames


def load_frames(count: int, seed: int, width: int, height: int):
    if "synthetic" in available_datasets():
        frames = open_dataset("synthetic", frames=count, seed=seed, protocol="gt", width=width, height=height)
        return frames, "the synthetic dataset"
    return plane_frames(count, seed, width, height), "analytic plane frames (no synthetic dataset registered)"


def samples_per_second(loader: DataLoader, epochs: int, on_batch=lambda batch: None) -> float:
    count = 0
    start = time.perf_counter()
    for epoch in range(epochs):
        loader.dataset.set_epoch(epoch)  # fresh sparse samples every epoch
        for batch in loader:
            on_batch(batch)
            count += batch["depth"].shape[0]
    return count / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=32)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--k", type=int, nargs=2, default=(100, 500), metavar=("LOW", "HIGH"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--size", type=int, nargs=2, default=(320, 240), metavar=("WIDTH", "HEIGHT"))
    parser.add_argument(
        "--sampler", default="geometry", help="the sampler of the transform and the batched draw"
    )
    args = parser.parse_args()

    frames, source = load_frames(args.frames, args.seed, *args.size)
    height, width = frames[0].depth.shape
    print(
        f"{len(frames)} frames of {width}x{height} from {source}; 2 workers, batch {args.batch_size}, "
        f"sampler {args.sampler}"
    )

    def loader(transform=None) -> DataLoader:
        return DataLoader(gt.FrameDataset(frames, transform), batch_size=args.batch_size, num_workers=2)

    plain = samples_per_second(loader(), args.epochs)
    transform = gt.SparseDepthTransform(tuple(args.k), sampler=args.sampler, seed=args.seed)
    with_transform = samples_per_second(loader(transform), args.epochs)

    device = "cuda" if torch.cuda.is_available() else "cpu"
    generator = torch.Generator(device=device).manual_seed(args.seed)

    def batched(batch):
        depth = batch["depth"][:, 0].to(device)
        gt.sample(depth, args.k[1], sampler=args.sampler, intrinsics=batch["intrinsics"], generator=generator)
        if device == "cuda":
            torch.cuda.synchronize()

    with_batched = samples_per_second(loader(), args.epochs, batched)
    print(f"plain loader:                               {plain:8.1f} samples/s")
    print(f"with SparseDepthTransform (K {args.k[0]}..{args.k[1]}):        {with_transform:8.1f} samples/s")
    print(f"plain + batched torch sampler on {device:<4} (K {args.k[1]}): {with_batched:8.1f} samples/s")


if __name__ == "__main__":
    main()
