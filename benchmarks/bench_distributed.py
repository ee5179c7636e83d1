"""The Ray executor against the local one: a ``colorization`` evaluation of synthetic frames.

Run: ``python benchmarks/bench_distributed.py [--frames 8] [--size 320x240] [--workers 2]
[--repeats 3]`` (needs the ``ray`` extra). Each repeat runs the same evaluation into fresh
folders twice, local first, then on a Ray instance started for it with ``--workers`` actors,
and prints per repeat and as medians: the local wall time, the Ray wall time, its start-up
(``ray.init`` plus the first worker ready, before any frame runs) and the speed-up with and
without the start-up. It checks that both executors wrote the same ``summary.csv``, and prints
the load average before and after each run: the development machine is shared, so timings
are only comparable within one run of this script. The mean seconds per completion of each
executor shows how much of its CPU a worker kept while the other ran.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

from geosparse.distributed import RayExecutor
from geosparse.evaluation import EvaluationConfig, run_evaluation


class _TimedStart:
    """An executor whose ``start`` notes the seconds until its session is ready."""

    def __init__(self, executor):
        self.executor, self.startup_s = executor, None

    @contextlib.contextmanager
    def start(self, job):
        begun = time.perf_counter()
        with self.executor.start(job) as session:
            self.startup_s = time.perf_counter() - begun
            yield session


def _config(frames: int, width: int, height: int, k: int) -> EvaluationConfig:
    return EvaluationConfig(
        dataset="synthetic",
        dataset_options={"frames": frames, "width": width, "height": height, "protocol": "sensor"},
        ks=(k,),
        samplers=("uniform", "geometry"),
        backends=("colorization",),
        seeds=(0,),
        bootstrap_resamples=1000,
        plots=False,
        progress=False,
    )


def _load() -> str:
    return "/".join(f"{v:.1f}" for v in os.getloadavg())


def _seconds_per_completion(out: Path) -> float:
    """Mean ``time_complete_s`` of a run: how fast each worker completed a unit while the others ran."""
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    return statistics.fmean(r["time_complete_s"] for r in records)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--size", default="320x240", help="frame width x height")
    parser.add_argument("--k", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.lower().split("x"))
    config = _config(args.frames, width, height, args.k)
    units = args.frames * 2
    print(
        f"colorization evaluation: {args.frames} synthetic frames {width}x{height}, K={args.k}, "
        f"uniform + geometry, 1 seed = {units} units; {os.cpu_count()} CPUs; Ray {args.workers} workers"
    )
    print(
        f"{'repeat':>6} {'local s':>8} {'ray s':>7} {'start-up s':>10} {'speed-up':>8} "
        f"{'w/o start-up':>12} {'s/completion local, ray':>24}  load 1/5/15 min before -> after"
    )
    local_s, ray_s, startup_s, per_unit = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            before = _load()
            begun = time.perf_counter()
            run_evaluation(config, Path(tmp) / f"local{repeat}")
            local_s.append(time.perf_counter() - begun)
            timed = _TimedStart(RayExecutor(workers=args.workers))
            begun = time.perf_counter()
            run_evaluation(config, Path(tmp) / f"ray{repeat}", executor=timed)
            ray_s.append(time.perf_counter() - begun)
            startup_s.append(timed.startup_s)
            same = [(Path(tmp) / f"{name}{repeat}" / "summary.csv").read_text() for name in ("local", "ray")]
            if same[0] != same[1]:
                raise SystemExit("the executors wrote different summary.csv files")
            per_unit.append(
                [_seconds_per_completion(Path(tmp) / f"{name}{repeat}") for name in ("local", "ray")]
            )
            print(
                f"{repeat:>6} {local_s[-1]:>8.1f} {ray_s[-1]:>7.1f} {startup_s[-1]:>10.1f} "
                f"{local_s[-1] / ray_s[-1]:>7.2f}x {local_s[-1] / (ray_s[-1] - startup_s[-1]):>11.2f}x "
                f"{per_unit[-1][0]:>15.2f}, {per_unit[-1][1]:.2f}  {before} -> {_load()}"
            )
    local, remote, startup = (statistics.median(v) for v in (local_s, ray_s, startup_s))
    print(
        f"median: local {local:.1f} s ({local / units:.2f} s/unit), ray {remote:.1f} s of which "
        f"start-up {startup:.1f} s; speed-up {local / remote:.2f}x, without the start-up "
        f"{local / (remote - startup):.2f}x; a completion took "
        f"{statistics.median(u[0] for u in per_unit):.2f} s "
        f"alone and {statistics.median(u[1] for u in per_unit):.2f} s beside the other worker; summary.csv "
        "identical"
    )


if __name__ == "__main__":
    main()
