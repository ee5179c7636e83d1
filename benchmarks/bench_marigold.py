"""Time per DDIM step of Marigold-DC guidance against plain Marigold denoising (its peer).

    python benchmarks/bench_marigold.py                      # toy random-weight pipeline
    python benchmarks/bench_marigold.py --checkpoint prs-eth/marigold-depth-v1-0 \\
        --size 304x228 --resolution 768 --steps 10           # the real model (GPU, weights cached)

A guided step adds a VAE decode and a backward pass through decoder and U-Net to the plain
step; the ratio says what the guidance costs. On CUDA both float32 and bfloat16 are timed.
Prints one line per (device, dtype, mode) and the guided/plain ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from geosparse.completion.marigold import MarigoldDCBackend, MarigoldDCConfig
from geosparse.testing import toy_pipeline


def _frame(width: int, height: int, k: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    sparse = np.zeros((height, width), np.float32)
    sparse.flat[rng.choice(sparse.size, k, replace=False)] = rng.uniform(0.5, 5.0, k)
    return rgb, sparse


def _seconds_per_step(args, device: str, dtype: str, guidance: bool, rgb, sparse) -> float:
    checkpoint = {"checkpoint": args.checkpoint} if args.checkpoint else {}
    config = MarigoldDCConfig(
        steps=args.steps,
        processing_resolution=args.resolution,
        device=device,
        dtype=dtype,
        guidance=guidance,
        seed=0,
        **checkpoint,
    )
    backend = MarigoldDCBackend(config, pipeline=None if args.checkpoint else toy_pipeline())
    backend.complete(rgb, sparse)  # warm-up: kernels, allocator, lazy initialisation
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    best = np.inf
    for _ in range(args.repeats):
        start = time.perf_counter()
        backend.complete(rgb, sparse)
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        best = min(best, time.perf_counter() - start)
    return best / args.steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", help="real Marigold checkpoint (id in the HF cache or directory)")
    parser.add_argument("--size", default="88x64", help="input WIDTHxHEIGHT (default 88x64)")
    parser.add_argument("--resolution", type=int, default=0, help="processing resolution (0 = input size)")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--k", type=int, default=100, help="sparse points")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1, help="CPU threads (1 is fastest for the toy model)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    width, height = (int(v) for v in args.size.lower().split("x"))
    rgb, sparse = _frame(width, height, args.k)
    runs = [("cpu", "fp32")]
    if torch.cuda.is_available():
        runs += [("cuda", "fp32"), ("cuda", "bf16")]
    model = args.checkpoint or "toy pipeline"
    print(
        f"{model}, input {width}x{height}, processing resolution {args.resolution}, {args.steps} steps, "
        f"K={args.k}, best of {args.repeats}"
    )
    for device, dtype in runs:
        if device == "cpu" and args.checkpoint and torch.cuda.is_available():
            continue  # the real model on a CPU takes minutes per step; not a useful number here
        plain = _seconds_per_step(args, device, dtype, False, rgb, sparse)
        guided = _seconds_per_step(args, device, dtype, True, rgb, sparse)
        name = torch.cuda.get_device_name() if device == "cuda" else "cpu"
        print(
            f"{name:>24s} {dtype}: plain {plain * 1e3:8.2f} ms/step, guided {guided * 1e3:8.2f} ms/step, "
            f"guided/plain {guided / plain:5.2f}"
        )


if __name__ == "__main__":
    main()
