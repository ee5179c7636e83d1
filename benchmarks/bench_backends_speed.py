"""Milliseconds per frame of the fast ``colorization`` and ``linear`` paths against their references.

Run: ``PYTHONPATH=src python benchmarks/bench_backends_speed.py [--k 500] [--repeats 3]``. One
thread (the script pins BLAS and numba to one before importing them). Frames: the TUM sample
frame of ../shared/data/rgbd/tum at 640×480 (protocol ``full``) and at 304×228
(``marigold-dc-nyu``); without ../shared, a synthetic room at both sizes (its simulated
sensor depth as the raw frame). For each frame it prints, all measured in the same run:

- ``colorization`` (the default, ``solver=multigrid``) against ``colorization:solver=direct``:
  median ms, their ratio, and how far apart the two completions are (median, 99th percentile
  and largest |difference| over the pixels without a sparse point), checked against the
  speed issue's bounds (median ≤ 1 mm, 99th percentile ≤ 1 cm);
- ``linear`` against the scipy implementation it replaced (Delaunay of every point plus
  ``find_simplex`` for every pixel), on K uniform points and on the raw depth frame (every
  valid pixel a point): median ms, ratio, and the largest difference and the share of
  missing pixels that differ by more than 1e-5 relative (on dense input those are pixels whose
  Delaunay cell has four or more co-circular corners, where either triangulation is valid);
  with ``--scattered N`` also on N uniform points of the frame (its holes filled first).
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial import Delaunay, QhullError  # noqa: E402

from geosparse.completion import get_backend  # noqa: E402
from geosparse.completion.interpolation import nearest_fill  # noqa: E402
from geosparse.datasets import open_dataset  # noqa: E402
from geosparse.samplers import sample  # noqa: E402

TUM = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd" / "tum"
#: The speed issue's bounds on |multigrid − direct| at 640×480, metres.
MEDIAN_BOUND, P99_BOUND = 1e-3, 1e-2


def legacy_linear(sparse: np.ndarray) -> np.ndarray:
    """The ``linear`` backend as it was: scipy Delaunay of all points, find_simplex per pixel."""
    dense = nearest_fill(sparse)
    rows, cols = np.nonzero(sparse > 0)
    if rows.size < 3:
        return dense
    try:
        triangulation = Delaunay(np.column_stack([rows, cols]).astype(np.float64))
    except QhullError:
        return dense
    h, w = sparse.shape
    pixels = np.mgrid[0:h, 0:w].reshape(2, -1).T.astype(np.float64)
    simplex = triangulation.find_simplex(pixels)
    inside = np.flatnonzero(simplex >= 0)
    transform = triangulation.transform[simplex[inside]]
    first_two = np.einsum("nij,nj->ni", transform[:, :2], pixels[inside] - transform[:, 2])
    weights = np.column_stack([first_two, 1.0 - first_two.sum(axis=1)])
    corners = sparse[rows, cols].astype(np.float64)[triangulation.simplices[simplex[inside]]]
    dense.ravel()[inside] = (weights * corners).sum(axis=1)
    return dense


def frames() -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, rgb, raw depth) at 640×480 and 304×228."""
    if TUM.is_dir():
        out = []
        for protocol in ("full", "marigold-dc-nyu"):
            frame = open_dataset("rgbd-folder", path=TUM, protocol=protocol)[0]
            h, w = frame.depth.shape
            out.append((f"TUM {w}x{h} ({protocol})", frame.rgb, frame.depth))
        return out
    out = []
    for w, h in ((640, 480), (304, 228)):
        frame = open_dataset("synthetic", frames=1, protocol="sensor", width=w, height=h)[0]
        out.append((f"synthetic room {w}x{h}", frame.rgb, frame.depth))
    return out


def timed(function, repeats: int, warm_up: bool = True) -> tuple[float, np.ndarray]:
    """(median seconds, last result) of ``repeats`` calls, after one untimed call that loads
    the compiled numba kernels (the scipy references need none)."""
    result = function() if warm_up else None
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), result


def colorization_row(rgb, sparse, repeats: int, direct_repeats: int) -> None:
    fast, slow = get_backend("colorization"), get_backend("colorization:solver=direct")
    t_fast, out_fast = timed(lambda: fast.complete(rgb, sparse), repeats)
    t_slow, out_slow = timed(lambda: slow.complete(rgb, sparse), direct_repeats, warm_up=False)
    gap = np.abs(out_fast.astype(np.float64) - out_slow)[sparse == 0]
    median, p99 = np.median(gap), np.percentile(gap, 99)
    verdict = "within" if median <= MEDIAN_BOUND and p99 <= P99_BOUND else "OUTSIDE"
    print(
        f"  colorization  multigrid {t_fast * 1e3:8.1f} ms   direct {t_slow * 1e3:8.1f} ms   "
        f"direct/multigrid {t_slow / t_fast:6.1f}x"
    )
    print(
        f"                |multigrid - direct|: median {median * 1e3:.4f} mm, 99th pct {p99 * 1e3:.4f} mm, "
        f"max {gap.max() * 1e3:.3f} mm ({verdict} the 1 mm / 1 cm bounds)"
    )


def linear_row(label: str, rgb, sparse, repeats: int) -> None:
    backend = get_backend("linear")
    t_new, new = timed(lambda: backend.complete(rgb, sparse), repeats)
    t_old, old = timed(lambda: legacy_linear(sparse), repeats, warm_up=False)
    missing = sparse == 0
    gap = np.abs(new.astype(np.float64) - old)[missing]
    differ = float((gap > 1e-5 * np.abs(old[missing])).mean())
    print(
        f"  linear {label:17s} new {t_new * 1e3:8.1f} ms   scipy {t_old * 1e3:8.1f} ms   "
        f"scipy/new {t_old / t_new:6.1f}x   max |diff| {gap.max():.2e} m, "
        f"{differ * 100:.2f} % of missing pixels differ"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=int, default=500, help="sparse points per frame (uniform draw)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each fast path")
    parser.add_argument("--direct-repeats", type=int, default=1, help="timed runs of the direct solve")
    parser.add_argument(
        "--scattered", type=int, default=0, help="also time linear on this many uniform points (e.g. 250000)"
    )
    args = parser.parse_args()
    print(f"median of {args.repeats} runs (direct: {args.direct_repeats}) after a warm-up, one thread")
    for name, rgb, depth in frames():
        sparse = sample(depth, args.k, sampler="uniform", seed=0).depth
        print(f"{name}: {int((depth > 0).sum())} valid pixels, K = {args.k}")
        colorization_row(rgb, sparse, args.repeats, args.direct_repeats)
        linear_row(f"K = {args.k}", rgb, sparse, args.repeats)
        linear_row("raw depth frame", rgb, depth, args.repeats)
        if 0 < args.scattered < depth.size:
            full = np.where(depth > 0, depth, np.median(depth[depth > 0])).astype(np.float32)
            scattered = sample(full, args.scattered, sampler="uniform", seed=0).depth
            linear_row(f"K = {args.scattered}", rgb, scattered, args.repeats)


if __name__ == "__main__":
    main()
