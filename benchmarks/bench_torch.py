"""Frames per second of the batched torch sampler next to the NumPy/numba path, same run.

The whole geometry sampler (normals + reliability + drawing K = 500 without replacement)
on batches of 16 VGA (640×480) depth maps: the NumPy/numba path frame by frame
(:func:`geosparse.sample`), the torch path on CPU (:func:`geosparse.torch.sample`) and on
CUDA when a GPU is present, printed as frames per second and as ratios to the NumPy path.
Also times the torch path's closed-form 3×3 eigen-decomposition against
``torch.linalg.eigh`` on the same covariances.

Frames: the real ones of ../shared/data/rgbd when present (repeated to fill the batch),
otherwise analytic scenes of tilted planes with depth steps, noise and holes.

    python benchmarks/bench_torch.py [--batch 16] [--k 500] [--repeats 3] [--rgbd DIR] [--analytic]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

import geosparse as gs
import geosparse.torch as gt
from geosparse.io import load_depth
from geosparse.torch import normals as torch_normals

RGBD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"
REAL = {"tum": (5000.0, "tum"), "nyu_raw": (1000.0, "nyu-depth"), "sun": (1000.0, "primesense")}


def real_frames(rgbd: Path) -> list[tuple[str, np.ndarray, gs.Intrinsics]]:
    frames = []
    for name, (scale, preset) in REAL.items():
        path = rgbd / name / "depth.png"
        if path.is_file():
            frames.append((name, load_depth(path, scale), gs.Intrinsics.preset(preset)))
    return frames


def analytic_frame(seed: int, height: int = 480, width: int = 640):
    """Two tilted planes meeting at a depth step, 1 % depth noise and 10 % holes."""
    rng = np.random.default_rng(seed)
    intr = gs.Intrinsics(525.0, 525.0, 319.5, 239.5)
    xn = (np.arange(width) - intr.cx) / intr.fx
    yn = (np.arange(height) - intr.cy) / intr.fy
    planes = []
    for _ in range(2):
        a, b, d = rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(1.5, 4.0)
        planes.append(d / (1.0 + a * xn[None, :] + b * yn[:, None]))
    depth = np.where(np.arange(width)[None, :] < rng.integers(200, 440), *planes)
    depth *= 1 + 0.01 * rng.standard_normal(depth.shape)
    depth[rng.random(depth.shape) < 0.1] = 0
    return f"analytic {seed}", depth.astype(np.float32), intr


def time_best(fn, repeats: int, sync=lambda: None) -> float:
    """Best seconds of ``fn`` over ``repeats`` calls after a warm-up call (the CPU is shared:
    the fastest run is the one least disturbed by other processes)."""
    fn()
    sync()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t0)
    return min(times)


def eigen_comparison(depth: torch.Tensor, intr, repeats: int, sync) -> tuple[float, float]:
    """Seconds of the closed-form decomposition and of torch.linalg.eigh on one batch's windows."""
    table = torch_normals.intrinsics_batch(intr, depth)
    points = torch_normals.backproject(depth, table)
    moments = torch_normals.window_moments(points, depth > 0, 2).flatten(1)
    moments = moments[:, moments[0] >= 5]

    step = torch_normals.CPU_CHUNK if depth.device.type == "cpu" else moments.shape[1]

    def closed_form():  # chunked as estimate_normals runs it on this device
        return [torch_normals.solve_moments(part) for part in moments.split(step, dim=1)]

    def eigh():
        n = moments[0]
        mean = moments[1:4] / n
        second = moments[[4, 5, 6, 5, 7, 8, 6, 8, 9]].T.reshape(-1, 3, 3) / n[:, None, None]
        cov = second - mean.T[:, :, None] * mean.T[:, None, :]
        values, vectors = torch.linalg.eigh(cov)
        ok = values[:, 1] > gs.geometry.DEGENERACY_RATIO * values[:, 2]
        return vectors[:, :, 0], values[:, 0] / values.sum(1), ok

    return time_best(closed_form, repeats, sync), time_best(eigh, repeats, sync)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--k", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rgbd", type=Path, default=RGBD, help="folder of the real frames")
    parser.add_argument(
        "--analytic", action="store_true", help="use the analytic scenes even with real frames"
    )
    args = parser.parse_args()

    frames = [] if args.analytic else real_frames(args.rgbd)
    source = f"real frames {', '.join(name for name, _, _ in frames)}"
    if not frames:
        frames = [analytic_frame(seed) for seed in range(4)]
        source = "analytic scenes" if args.analytic else f"analytic scenes (no real frames in {args.rgbd})"
    batch = [frames[i % len(frames)] for i in range(args.batch)]
    depth = torch.from_numpy(np.stack([d for _, d, _ in batch]))
    intrinsics = [intr for _, _, intr in batch]
    import numba

    print(f"{args.batch} x 640x480 frames from {source}; K = {args.k}; best of {args.repeats}")
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} CPU threads; numba {numba.__version__}, "
        f"{numba.get_num_threads()} threads"
    )

    rng = np.random.default_rng(0)

    def numpy_path():
        for _, d, intr in batch:
            gs.sample(d, args.k, intrinsics=intr, rng=rng)

    seconds = {"numpy/numba (CPU)": time_best(numpy_path, args.repeats)}
    print(f"numba threading layer: {numba.threading_layer()}")
    generator = torch.Generator().manual_seed(0)
    seconds["torch CPU"] = time_best(
        lambda: gt.sample(depth, args.k, intrinsics=intrinsics, generator=generator), args.repeats
    )
    cpu_eigen = eigen_comparison(depth[:1], intrinsics[:1], args.repeats, lambda: None)
    cuda_eigen = None
    if torch.cuda.is_available():
        device_depth = depth.cuda()
        cuda_generator = torch.Generator(device="cuda").manual_seed(0)
        seconds[f"torch CUDA ({torch.cuda.get_device_name()})"] = time_best(
            lambda: gt.sample(device_depth, args.k, intrinsics=intrinsics, generator=cuda_generator),
            args.repeats,
            torch.cuda.synchronize,
        )
        cuda_eigen = eigen_comparison(device_depth, intrinsics, args.repeats, torch.cuda.synchronize)
    else:
        print("no CUDA device: GPU numbers not measured")

    baseline = seconds["numpy/numba (CPU)"]
    print(f"\n{'path':<40}{'s/batch':>9}{'frames/s':>10}{'vs numpy':>10}")
    for name, value in seconds.items():
        print(f"{name:<40}{value:9.3f}{args.batch / value:10.1f}{baseline / value:9.2f}x")
    print("\neigen-decomposition of the windows (closed form vs torch.linalg.eigh, float64)")
    print(
        f"  CPU, 1 frame:  closed form {cpu_eigen[0]:.3f} s, eigh {cpu_eigen[1]:.3f} s, "
        f"eigh / closed form = {cpu_eigen[1] / cpu_eigen[0]:.1f}x"
    )
    if cuda_eigen is not None:
        print(
            f"  CUDA, batch:   closed form {cuda_eigen[0]:.4f} s, eigh {cuda_eigen[1]:.4f} s, "
            f"eigh / closed form = {cuda_eigen[1] / cuda_eigen[0]:.1f}x"
        )


if __name__ == "__main__":
    main()
