"""Milliseconds per 304×228 frame of the ``active`` sampler next to the coverage samplers it is
compared with, same run, and the ratios.

The frame is the TUM sample of ../shared/data/rgbd under the Marigold-DC protocol (resize
320×240, centre crop 304×228) when present, else a synthetic room rendered at 304×228. Each
sampler draws K points (``--k``, default 200 and 500) with a new seed per call; median of
``--repeats`` calls after a warm-up (which also loads the model). ``learned`` alone (one
completion of a ``poisson-disk:weight=geometry`` draw) is timed too: ``active`` with R rounds
costs about R − 1 of those plus the reliability map.

    python benchmarks/bench_active.py [--repeats 7] [--k 200 500] [--rounds 4]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from geosparse.completion import get_backend
from geosparse.datasets import open_dataset
from geosparse.samplers import sample

RGBD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"


def frame_304x228():
    if (RGBD / "tum").is_dir():
        return open_dataset("rgbd-folder", path=str(RGBD / "tum"), protocol="marigold-dc-nyu")[
            0
        ], "TUM sample"
    return open_dataset("synthetic", frames=1, seed=0, width=304, height=228)[0], "synthetic room"


def median_ms(fn, repeats: int) -> float:
    fn(0)  # warm-up: numba compilation, the model's weights
    times = []
    for seed in range(1, repeats + 1):
        start = time.perf_counter()
        fn(seed)
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--k", type=int, nargs="+", default=[200, 500])
    parser.add_argument("--rounds", type=int, default=4)
    args = parser.parse_args()
    frame, what = frame_304x228()
    height, width = frame.depth.shape
    print(f"{what}, {width}x{height}, median of {args.repeats} calls, one thread")
    learned = get_backend("learned")
    active = f"active:backend=learned,rounds={args.rounds},weight=geometry"
    for k in args.k:

        def draw(spec, k=k):
            return lambda seed: sample(
                frame.depth, k, sampler=spec, intrinsics=frame.intrinsics, rgb=frame.rgb, seed=seed
            )

        base = sample(
            frame.depth, k, sampler="poisson-disk:weight=geometry", intrinsics=frame.intrinsics, seed=0
        )
        times = {
            "uniform": median_ms(draw("uniform"), args.repeats),
            "poisson-disk:weight=geometry": median_ms(draw("poisson-disk:weight=geometry"), args.repeats),
            active: median_ms(draw(active), args.repeats),
            "learned completion (one)": median_ms(
                lambda seed, base=base: learned.complete(frame.rgb, base.depth, frame.intrinsics),
                args.repeats,
            ),
        }
        reference = times["poisson-disk:weight=geometry"]
        print(f"K = {k}")
        for name, ms in times.items():
            print(f"  {name:55s} {ms:9.1f} ms  ({ms / reference:7.1f} x poisson-disk:weight=geometry)")
        print(f"  active / learned completion: {times[active] / times['learned completion (one)']:.2f}")


if __name__ == "__main__":
    main()
