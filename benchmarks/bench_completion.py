"""Seconds per frame of each completion backend at 640×480, and the three colorization solvers.

Run: ``PYTHONPATH=src python benchmarks/bench_completion.py [--k 500] [--repeats 1]``. Uses the
TUM sample frame from ../shared/data/rgbd when present, else a synthetic textured scene of the
same size. Prints the time of each backend and its ratio to the direct colorization solve, and
the largest difference of each iterative colorization solver from the direct one. The fast
paths against their references at two sizes: ``benchmarks/bench_backends_speed.py``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from geosparse.completion import get_backend
from geosparse.samplers import sample

TUM = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd" / "tum"
DIRECT = "colorization:solver=direct"
BACKENDS = ("nearest", "linear", "colorization", DIRECT, "colorization:solver=bicgstab")
WARM_UP = ("linear", "colorization")


def load_frame() -> tuple[np.ndarray, np.ndarray, str]:
    if TUM.is_dir():
        from geosparse.io import load_depth, load_rgb

        return load_rgb(TUM / "color.png"), load_depth(TUM / "depth.png", 5000), "TUM sample frame"
    rows, cols = np.mgrid[0:480, 0:640]
    depth = (1.5 + 0.002 * rows + 0.5 * (cols > 320)).astype(np.float32)
    rgb = np.stack([(cols > 320) * 200 + 20, rows % 256, (rows * cols) % 256], -1).astype(np.uint8)
    return rgb, depth, "synthetic 640x480 scene"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    rgb, depth, what = load_frame()
    sparse = sample(depth, args.k, sampler="uniform", seed=0).depth
    print(f"{what}, {depth.shape[1]}x{depth.shape[0]}, K={args.k}, best of {args.repeats}")
    seconds, outputs = {}, {}
    for spec in BACKENDS:
        backend = get_backend(spec)
        if spec in WARM_UP:
            backend.complete(rgb, sparse)  # loads the compiled numba kernels
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            outputs[spec] = backend.complete(rgb, sparse)
            times.append(time.perf_counter() - start)
        seconds[spec] = min(times)
        mae = float(np.abs(outputs[spec] - depth)[depth > 0].mean())
        print(f"{spec:32s} {seconds[spec]:8.3f} s   MAE {mae:.4f} m")
    reference = seconds[DIRECT]
    for spec in BACKENDS:
        print(f"{spec:32s} {seconds[spec] / reference:8.2f} x the time of colorization (direct)")
    for spec in ("colorization", "colorization:solver=bicgstab"):
        gap = np.abs(outputs[spec] - outputs[DIRECT]).max()
        print(f"largest |{spec} - direct| difference: {gap:.2e} m")


if __name__ == "__main__":
    main()
