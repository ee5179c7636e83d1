"""Milliseconds per 304×228 and per 640×480 frame of the ``learned`` backend next to
``colorization``, same run, and training throughput (samples/s) of the network at 160×120 and
320×240.

Inference: the shipped model (or ``--checkpoint``) on one frame with K = 500 uniform points,
median of ``--repeats`` calls after a warm-up, with 1 and with all torch threads; the same for
``colorization`` (direct solver), then the ratio. The frames are the TUM sample of
../shared/data/rgbd under the Marigold-DC protocol (resize 320×240, centre crop 304×228) and at
its native 640×480 when present, else a synthetic room rendered at those sizes. At 640×480 the
network runs at 320×240 (its working scale), so the time includes the reduction, the
upsampling and the restoring of the sparse values.

Training: AdamW steps of the default network on batches of 8 synthetic frames (inputs
prepared beforehand, so only the network's forward and backward pass count), fp32 and bf16
autocast, median seconds per step over ``--train-steps`` steps, as samples per second, with
``--train-threads`` torch threads (default 1).

    python benchmarks/bench_learned.py [--repeats 15] [--train-steps 6] [--checkpoint PATH] [--no-train]
        [--device cpu|cuda] [--train-threads 1]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from geosparse.completion import get_backend
from geosparse.datasets import open_dataset
from geosparse.learn import DepthCompletionNet, SceneCache, TrainingTransform
from geosparse.learn.training import training_loss
from geosparse.samplers import sample
from geosparse.torch import FrameDataset

RGBD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"


def inference_frame(protocol: str) -> tuple[np.ndarray, np.ndarray, str]:
    """The benchmark frame under ``marigold-dc-nyu`` (304×228) or ``full`` (640×480)."""
    if (RGBD / "tum").is_dir():
        frame = open_dataset("rgbd-folder", path=str(RGBD / "tum"), protocol=protocol)[0]
        what = f"TUM sample frame ({protocol} protocol)"
    else:
        width, height = (304, 228) if protocol == "marigold-dc-nyu" else (640, 480)
        frame = open_dataset("synthetic", frames=1, seed=0, width=width, height=height)[0]
        what = "synthetic room"
    sparse = sample(frame.depth, 500, sampler="uniform", seed=0).depth
    return frame.rgb, sparse, f"{what}, {frame.depth.shape[1]}x{frame.depth.shape[0]}, K=500"


def median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000.0 * statistics.median(times)


def bench_inference(repeats: int, checkpoint: str | None, device: torch.device, protocol: str) -> None:
    rgb, sparse, what = inference_frame(protocol)
    spec = "learned" if checkpoint is None else f"learned:checkpoint={checkpoint}"
    spec += ("," if checkpoint else ":") + f"device={device}"
    learned, colorization = get_backend(spec), get_backend("colorization")
    print(f"inference on {what}; median of {repeats} (colorization: {max(3, repeats // 5)})")
    threads = torch.get_num_threads()
    results = {}
    for n in sorted({1, threads}):
        torch.set_num_threads(n)
        results[f"learned, {n} thread{'s' if n > 1 else ''}"] = median_ms(
            lambda: learned.complete(rgb, sparse), repeats
        )
    torch.set_num_threads(threads)
    reference = median_ms(lambda: colorization.complete(rgb, sparse), max(3, repeats // 5))
    for name, ms in results.items():
        print(f"{name:24s} {ms:9.1f} ms   {ms / reference:6.3f} x colorization")
    print(f"{'colorization':24s} {reference:9.1f} ms   {1:6.3f} x colorization")


def training_batch(width: int, height: int, batch: int) -> dict:
    cache = SceneCache(Path("bench-output") / "cache", 1, width, height)
    cache.ensure(batch, progress=False)
    model = DepthCompletionNet()
    transform = TrainingTransform(["uniform"], (100, 500), (width, height), model.multiple, seed=0)
    dataset = FrameDataset(cache.frames(batch, "gt"), transform)
    return torch.utils.data.default_collate([dataset[i] for i in range(batch)])


def training_step(batch: dict, precision: str, device: torch.device):
    """One AdamW step of a fresh default network on ``batch``, as a function."""
    torch.manual_seed(0)
    model = DepthCompletionNet().to(device, memory_format=torch.channels_last).train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3)
    inputs = {
        n: batch[n].to(device).contiguous(memory_format=torch.channels_last)
        for n in ("rgb", "sparse", "prefill", "distance")
    }
    gt = batch["gt"].to(device)

    def step():
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=precision == "bf16"):
            prediction, log_scale = model.distribution(**inputs)
        loss = training_loss(prediction, log_scale, gt, inputs["sparse"], 0.1)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if device.type == "cuda":
            torch.cuda.synchronize()

    return step


def bench_training(steps: int, batch_size: int, threads: int, device: torch.device) -> None:
    torch.set_num_threads(threads)
    where = (
        torch.cuda.get_device_name(device)
        if device.type == "cuda"
        else f"CPU, {torch.get_num_threads()} torch threads"
    )
    print(f"training throughput, batch {batch_size}, {where}, median of {steps} steps")
    for width, height in ((160, 120), (320, 240)):
        batch = training_batch(width, height, batch_size)
        rates = {
            precision: batch_size / (median_ms(training_step(batch, precision, device), steps) / 1000.0)
            for precision in ("fp32", "bf16")
        }
        print(
            f"{width}x{height}: fp32 {rates['fp32']:6.1f} samples/s, bf16 {rates['bf16']:6.1f} samples/s "
            f"({rates['bf16'] / rates['fp32']:.2f} x fp32)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--checkpoint", help="a checkpoint instead of the shipped model")
    parser.add_argument("--train-steps", type=int, default=6)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument(
        "--train-threads",
        type=int,
        default=1,
        help="torch threads of the training benchmark (default 1, as the shipped model's run)",
    )
    parser.add_argument("--no-train", action="store_true", help="skip the training throughput")
    parser.add_argument(
        "--device", default="cpu", help="cpu (default) or cuda, for the learned backend and training"
    )
    args = parser.parse_args()
    device = torch.device(args.device)
    for protocol in ("marigold-dc-nyu", "full"):
        bench_inference(args.repeats, args.checkpoint, device, protocol)
    if not args.no_train:
        bench_training(args.train_steps, args.batch, args.train_threads, device)


if __name__ == "__main__":
    main()
