"""Time per VGA frame of every registered sampler, against uniform and geometry in the same run.

Uses the real frames of ``../shared/data/rgbd`` (docs/method.md, Data), at one numba thread by default
(the samplers' kernels are serial; the normals are not). For every sampler it prints the
median and the minimum over ``--repeats`` runs of

- the sampler with the frame's normals given (``normals=``), and
- the sampler end to end (normals estimated inside, as ``geosparse sample`` does),

the ratios of the median to ``uniform`` and to ``geometry``, and the weighted draw alone. (The
comparison with the implementations before the weighted urn, ``legacy_samplers.py``, was
removed with them; docs/speed.md keeps its numbers.) Also each sampler's coverage distance
(mean pixel distance from a valid pixel to the nearest sample) and the smallest distance between
two samples, and the load average before and after: the machine is shared, so medians move
with the load and minima less.

    python benchmarks/bench_samplers_extra.py [--data DIR] [--repeats 30] [--k 100 500] [--threads 1]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numba
import numpy as np
from scipy.spatial import cKDTree

from geosparse import Intrinsics, estimate_normals, reliability, sample
from geosparse.evaluation.metrics import coverage_distance
from geosparse.io import load_depth, load_rgb
from geosparse.samplers.draws import weighted_without_replacement

FRAMES = {  # folder: (colour file, depth units per metre, intrinsics preset) — docs/method.md, Data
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
#: the paper's sampler and the recommended one
PAPER, RECOMMENDED = "geometry", "poisson-disk:weight=geometry"


def times(fn, repeats: int) -> tuple[float, float]:
    """(median, minimum) seconds of ``fn`` over ``repeats`` calls after one warm-up call."""
    fn()
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - start)
    return statistics.median(runs), min(runs)


def min_pair_distance(rows, cols) -> float:
    points = np.stack([rows, cols], axis=1).astype(np.float64)
    distance, _ = cKDTree(points).query(points, k=2)
    return float(distance[:, 1].min())


def ms(pair: tuple[float, float]) -> str:
    return f"{pair[0] * 1e3:7.2f} {pair[1] * 1e3:7.2f}"


def bench_frame(depth, rgb, intr, ks, repeats: int) -> None:
    """Print the tables of one frame."""
    normals = estimate_normals(depth, intr)
    t_normals = times(lambda: estimate_normals(depth, intr), repeats)
    valid = depth > 0
    print(
        f"{depth.shape[1]}x{depth.shape[0]}, {int(valid.sum())} valid pixels; "
        f"normal estimation median {t_normals[0] * 1e3:.1f} ms, min {t_normals[1] * 1e3:.1f} ms"
    )
    score = reliability(normals)
    rng = np.random.default_rng(0)
    for k in ks:
        new = times(lambda k=k: weighted_without_replacement(score, k, rng), repeats)
        print(
            f"  K={k}: weighted draw from {int((score > 0).sum())} weights (normals given): "
            f"urn {ms(new)} ms (median, min)"
        )
    for k in ks:
        print(f"  K={k}")
        print(
            f"    {'sampler':44s} {'given: med':>10s} {'min':>7s} {'end to end':>11s} {'min':>7s} "
            f"{'/uniform':>8s} {'/geometry':>9s} {'coverage':>8s} {'min pair':>8s}"
        )
        rows = {}
        for spec in SAMPLERS:

            def draw(spec=spec, k=k, seed=0, given=True):
                return sample(
                    depth,
                    k,
                    sampler=spec,
                    intrinsics=intr,
                    rgb=rgb,
                    normals=normals if given else None,
                    seed=seed,
                )

            results = [draw(seed=s) for s in range(5)]
            coverage = np.mean([coverage_distance(valid, r.rows, r.cols) for r in results])
            spread = np.mean([min_pair_distance(r.rows, r.cols) for r in results])
            rows[spec] = (
                times(draw, repeats),
                times(lambda d=draw: d(given=False), repeats),
                coverage,
                spread,
            )
        for spec in SAMPLERS:
            given, whole, coverage, spread = rows[spec]
            print(
                f"    {spec:44s} {ms(given)}    {ms(whole)} {given[0] / rows['uniform'][0][0]:8.1f} "
                f"{given[0] / rows['geometry'][0][0]:9.2f} {coverage:8.2f} {spread:8.2f}"
            )
        paper, recommended = rows[PAPER][1], rows[RECOMMENDED][1]
        print(
            f"    end to end, recommended / paper's geometry: median {recommended[0] / paper[0]:.2f}, "
            f"min {recommended[1] / paper[1]:.2f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    default_data = Path(__file__).resolve().parents[1].parent / "shared" / "data"
    parser.add_argument("--data", type=Path, default=default_data)
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--k", type=int, nargs="+", default=[100, 500])
    parser.add_argument("--threads", type=int, default=1, help="numba threads (the normals use them)")
    args = parser.parse_args()
    numba.set_num_threads(args.threads)
    for spec in (
        "poisson-disk",
        "stratified",
        "geometry",
    ):  # numba compiles here, untimed
        sample(np.ones((8, 8), dtype=np.float32), 4, sampler=spec, intrinsics=Intrinsics(8, 8, 4, 4), seed=0)
    load = os.getloadavg()
    print(
        f"numba threads {numba.get_num_threads()}; load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} "
        f"on {os.cpu_count()} CPUs; times in ms, median and minimum of {args.repeats} runs"
    )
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
    load = os.getloadavg()
    print(f"\nload average at the end {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}")


if __name__ == "__main__":
    main()
