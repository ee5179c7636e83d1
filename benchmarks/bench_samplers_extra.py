"""Time per VGA frame of every registered sampler, against uniform and geometry in the same run.

Uses the real frames of ``../shared/data/rgbd`` (METHOD §8). Normals are estimated once per
frame and shared, so the times are those of the sampler itself; the normal estimation is
timed on its own line. Also prints each sampler's coverage distance (mean pixel distance from a
valid pixel to the nearest sample) and the smallest distance between two samples.

    python benchmarks/bench_samplers_extra.py [--data DIR] [--repeats 5] [--k 100 500]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from geosparse import Intrinsics, estimate_normals, sample
from geosparse.evaluation.metrics import coverage_distance
from geosparse.io import load_depth, load_rgb

FRAMES = {  # folder: (colour file, depth units per metre, intrinsics preset) — METHOD §8
    "nyu_raw": ("color.png", 1000.0, "nyu-depth"),
    "tum": ("color.png", 5000.0, "tum"),
    "sun": ("color.jpg", 1000.0, "primesense"),
}
SAMPLERS = [
    "uniform",
    "geometry",
    "bernoulli",
    "stratified",
    "stratified:weight=geometry",
    "stratified:weight=geometry,pick=max",
    "poisson-disk",
    "poisson-disk:weight=geometry",
    "stereo",
    "mixture:lam=0.5",
    "geometry:curvature=2,distance=kinect,edges=3",
]


def best_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def min_pair_distance(rows, cols) -> float:
    points = np.stack([rows, cols], axis=1).astype(np.float64)
    distance, _ = cKDTree(points).query(points, k=2)
    return float(distance[:, 1].min())


def bench_frame(depth, rgb, intr, ks, repeats: int) -> None:
    """Print the table of one frame."""
    normals = estimate_normals(depth, intr)
    t_normals = best_time(lambda: estimate_normals(depth, intr), repeats)
    valid = depth > 0
    print(
        f"{depth.shape[1]}x{depth.shape[0]}, {int(valid.sum())} valid pixels; "
        f"normal estimation {t_normals * 1e3:.1f} ms (not included below)"
    )
    for k in ks:
        print(f"  K={k}")
        print(
            f"    {'sampler':44s} {'ms':>8s} {'/uniform':>9s} {'/geometry':>9s} {'coverage px':>11s} "
            f"{'min pair px':>11s}"
        )
        rows = []
        for spec in SAMPLERS:

            def draw(spec=spec, k=k, seed=0):
                return sample(depth, k, sampler=spec, intrinsics=intr, rgb=rgb, normals=normals, seed=seed)

            results = [draw(seed=s) for s in range(5)]
            coverage = np.mean([coverage_distance(valid, r.rows, r.cols) for r in results])
            spread = np.mean([min_pair_distance(r.rows, r.cols) for r in results])
            rows.append((spec, best_time(draw, repeats), coverage, spread))
        times = {spec: t for spec, t, _, _ in rows}
        for spec, t, coverage, spread in rows:
            print(
                f"    {spec:44s} {t * 1e3:8.1f} {t / times['uniform']:9.1f} "
                f"{t / times['geometry']:9.2f} {coverage:11.2f} {spread:11.2f}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    default_data = Path(__file__).resolve().parents[1].parent / "shared" / "data"
    parser.add_argument("--data", type=Path, default=default_data)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--k", type=int, nargs="+", default=[100, 500])
    args = parser.parse_args()
    sample(
        np.ones((8, 8), dtype=np.float32), 4, sampler="poisson-disk", seed=0
    )  # numba compiles here, untimed
    for folder, (colour, scale, preset) in FRAMES.items():
        root = args.data / "rgbd" / folder
        if not root.is_dir():
            print(f"skip {folder}: {root} not found")
            continue
        print(f"\n{folder}: ", end="")
        bench_frame(
            load_depth(root / "depth.png", scale),
            load_rgb(root / colour),
            Intrinsics.preset(preset),
            args.k,
            args.repeats,
        )


if __name__ == "__main__":
    main()
