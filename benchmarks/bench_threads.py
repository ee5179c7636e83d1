"""Thread counts for training and the batched torch samplers: the default against one thread.

Run: ``PYTHONPATH=src python benchmarks/bench_threads.py [--repeats 3] [--steps 12]``. Every
configuration runs in a fresh process (thread pools are set once per process), the
configurations alternate within each repeat, and the script prints the median seconds of each
and the ratio to the chosen default, all measured in the same run:

- ``train``: ``geosparse train --steps N`` on a small pre-rendered synthetic cache (16 training
  and 8 validation scenes, 160×120, batch 8): the seconds of the training steps
  (``train_seconds`` of run.json: sampling, pre-fill, forward, backward, optimizer);
- ``sampler``: ``geosparse.torch.sample`` of a (8, 120, 160) CPU batch, K = 300, with the
  recommended ``poisson-disk:weight=geometry`` (normals and scores in torch, draws by the numba
  kernels) and with ``parallel=True`` (every step in tensor operations).

Configurations: torch's own default (``torch.get_num_threads()``, numba's default), one
thread for both, and geosparse's choice (:func:`geosparse.threads.plan_threads`, what
``geosparse train`` uses unless ``--threads`` is given).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CONFIGS = {
    "torch default": {},
    "1 thread": {"threads": 1},
    "geosparse default": {"plan": True},
}


def _child(kind: str, setting: dict, cache: str, steps: int) -> float:
    """Seconds of one measurement, in this (fresh) process."""
    if setting.get("threads"):
        os.environ["NUMBA_NUM_THREADS"] = str(setting["threads"])
    import torch

    from geosparse.threads import apply_threads, plan_threads

    if setting.get("threads"):
        torch.set_num_threads(setting["threads"])
    if setting.get("plan"):
        apply_threads(plan_threads(None, workers=0))
    if kind == "train":
        from geosparse.learn import TrainConfig, train

        with tempfile.TemporaryDirectory() as out:
            config = TrainConfig(
                out=out,
                steps=steps,
                scenes=16,
                validation_scenes=8,
                validate_every=10_000,
                cache=cache,
                progress=False,
                threads=torch.get_num_threads(),
            )
            train(config)
            return json.loads((Path(out) / "run.json").read_text())["train_seconds"]
    import geosparse.torch as gt
    from geosparse.datasets import open_dataset

    frames = open_dataset("synthetic", frames=8, seed=5, width=160, height=120)
    depth = torch.from_numpy(__import__("numpy").stack([f.depth for f in frames]))
    intr = [f.intrinsics for f in frames]
    parallel = kind == "sampler-parallel"
    generator = torch.Generator().manual_seed(0)
    gt.sample(depth, 300, intrinsics=intr, generator=generator, parallel=parallel)  # compile, warm
    started = time.perf_counter()
    for _ in range(3):
        gt.sample(depth, 300, intrinsics=intr, generator=generator, parallel=parallel)
    return (time.perf_counter() - started) / 3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=12)
    parser.add_argument("--kinds", default="train,sampler,sampler-parallel")
    parser.add_argument("--child", nargs=3, metavar=("KIND", "CONFIG", "CACHE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        kind, name, cache = args.child
        print(json.dumps(_child(kind, CONFIGS[name], cache, args.steps)))
        return
    from geosparse.threads import plan_threads

    print(f"cores available: {len(os.sched_getaffinity(0))}; geosparse's choice: {plan_threads(None, 0)}")
    with tempfile.TemporaryDirectory() as cache:
        _prerender(cache, args.steps)
        for kind in args.kinds.split(","):
            times = {name: [] for name in CONFIGS}
            for _ in range(args.repeats):
                for name in CONFIGS:
                    command = [
                        sys.executable,
                        __file__,
                        "--steps",
                        str(args.steps),
                        "--child",
                        kind,
                        name,
                        cache,
                    ]
                    result = subprocess.run(command, capture_output=True, text=True)
                    if result.returncode:
                        raise SystemExit(f"{kind} / {name} failed:\n{result.stderr}")
                    times[name].append(float(result.stdout.strip().splitlines()[-1]))
            base = statistics.median(times["geosparse default"])
            for name, values in times.items():
                median = statistics.median(values)
                listed = ", ".join(f"{v:.3f}" for v in values)
                print(f"{kind:17s} {name:18s} median {median:7.3f} s  (all {listed})  {median / base:5.2f}x")


def _prerender(cache: str, steps: int) -> None:
    """Render the scenes once, so the timed runs only train."""
    from geosparse.learn import TrainConfig, train

    with tempfile.TemporaryDirectory() as out:
        train(TrainConfig(out=out, steps=1, scenes=16, validation_scenes=8, cache=cache, progress=False))


if __name__ == "__main__":
    main()
