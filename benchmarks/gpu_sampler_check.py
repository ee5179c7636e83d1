"""Frames per second of the batched torch pipeline on CUDA, per sampler, against 1000 VGA frames/s.

For a batch of 16 VGA (640×480) depth maps (the real frames of ../shared/data/rgbd repeated,
or analytic scenes without them) it times on the GPU, with ``torch.cuda.synchronize``:

- normals + reliability (``geosparse.torch.reliability``) alone;
- every sampler of ``geosparse.torch.sample`` end to end (normals and reliability included
  where the sampler weights by geometry), K = 500;
- the coverage-aware draws alone, from precomputed weights;

and prints the median and minimum seconds per batch over ``--repeats`` runs, frames per second
(from the median) and the ratio to the goal of 1000 VGA frames per second. It also checks on the
device that every Poisson-disk sample has K distinct pixels, pairwise at least its radius
apart, and that the same generator seed gives the same draws. Without CUDA it says so and
exits 0. About a minute on one GPU.

    python benchmarks/gpu_sampler_check.py [--batch 16] [--k 500] [--repeats 10] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

import geosparse as gs
import geosparse.torch as gt
from geosparse.io import load_depth
from geosparse.torch import spatial

RGBD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"
REAL = {"tum": (5000.0, "tum"), "nyu_raw": (1000.0, "nyu-depth"), "sun": (1000.0, "primesense")}
SAMPLERS = [
    "uniform",
    "geometry",
    "stratified",
    "stratified:weight=geometry",
    "poisson-disk",
    "poisson-disk:weight=geometry",
]
GOAL_FPS = 1000.0


def frames(count: int) -> tuple[np.ndarray, list[gs.Intrinsics], str]:
    found = [
        (load_depth(RGBD / n / "depth.png", s), gs.Intrinsics.preset(p))
        for n, (s, p) in REAL.items()
        if (RGBD / n / "depth.png").is_file()
    ]
    source = "real frames " + ", ".join(n for n in REAL if (RGBD / n / "depth.png").is_file())
    if not found:
        rng = np.random.default_rng(0)
        intr = gs.Intrinsics(525.0, 525.0, 319.5, 239.5)
        xn, yn = (np.arange(640) - 319.5) / 525.0, (np.arange(480) - 239.5) / 525.0
        for _ in range(4):
            a, b, d = rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(1.5, 4.0)
            depth = (d / (1.0 + a * xn[None, :] + b * yn[:, None])).astype(np.float32)
            depth[rng.random(depth.shape) < 0.1] = 0
            found.append((depth, intr))
        source = "analytic planes"
    chosen = [found[i % len(found)] for i in range(count)]
    return np.stack([d for d, _ in chosen]), [i for _, i in chosen], source


def timed(fn, repeats: int, sync) -> tuple[float, float]:
    """(median, min) seconds of ``fn`` on the device, after two warm-up calls."""
    for _ in range(2):
        fn()
    sync()
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        sync()
        runs.append(time.perf_counter() - start)
    return statistics.median(runs), min(runs)


def check_poisson(drawn, k: int) -> str:
    """Distinct pixels, pairwise ≥ the radius, on the device; returns a one-line verdict."""
    rows, cols = drawn.rows.double(), drawn.cols.double()
    points = torch.stack([rows, cols], dim=2)
    distance = torch.cdist(points, points) + torch.eye(k, device=points.device, dtype=points.dtype) * 1e9
    closest = distance.flatten(1).min(dim=1).values
    distinct = all(int(torch.unique(row).numel()) == k for row in drawn.indices)
    spaced = bool((closest >= drawn.radius - 1e-9).all())
    return (
        f"distinct {distinct}, pairs >= radius {spaced} (radius {float(drawn.radius.min()):.2f}–"
        f"{float(drawn.radius.max()):.2f} px, closest pair {float(closest.min()):.2f} px)"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--k", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--json", type=Path, help="also write the numbers to this file")
    parser.add_argument("--device", default="cuda", help="cpu only to try the script out (slow)")
    args = parser.parse_args()
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        print("no CUDA device: nothing measured (this check needs a GPU)")
        return 0
    depth_np, intrinsics, source = frames(args.batch)
    depth = torch.from_numpy(depth_np).to(args.device)
    cuda = depth.device.type == "cuda"
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    device = torch.cuda.get_device_name() if cuda else f"CPU ({torch.get_num_threads()} threads)"
    print(
        f"{device}; torch {torch.__version__}; {args.batch} x 640x480 from {source}; K = {args.k}; "
        f"median and min of {args.repeats} runs"
    )
    rows = {}
    rows["normals + reliability"] = timed(lambda: gt.reliability(depth, intrinsics), args.repeats, sync)
    weights = gt.reliability(depth, intrinsics)
    valid = (depth > 0).float()
    for name, w in (("reliability", weights), ("valid", valid)):
        rows[f"stratified draws from {name}"] = timed(
            lambda w=w: spatial.stratified_draws(
                w, args.k, torch.Generator(device=args.device).manual_seed(0)
            ),
            args.repeats,
            sync,
        )
        rows[f"poisson-disk draws from {name}"] = timed(
            lambda w=w: spatial.poisson_disk_draws(
                w, args.k, torch.Generator(device=args.device).manual_seed(0)
            ),
            args.repeats,
            sync,
        )
    for spec in SAMPLERS:
        rows[f"sample {spec}"] = timed(
            lambda spec=spec: gt.sample(
                depth,
                args.k,
                sampler=spec,
                intrinsics=intrinsics,
                generator=torch.Generator(device=args.device).manual_seed(0),
            ),
            args.repeats,
            sync,
        )
    print(f"\n{'stage':<44}{'median s':>10}{'min s':>9}{'frames/s':>10}{'/ goal':>8}")
    for name, (median, least) in rows.items():
        fps = args.batch / median
        print(f"{name:<44}{median:10.4f}{least:9.4f}{fps:10.0f}{fps / GOAL_FPS:8.2f}")
    verdicts = {}
    for spec in ("poisson-disk", "poisson-disk:weight=geometry"):
        a = gt.sample(
            depth,
            args.k,
            sampler=spec,
            intrinsics=intrinsics,
            generator=torch.Generator(device=args.device).manual_seed(3),
        )
        b = gt.sample(
            depth,
            args.k,
            sampler=spec,
            intrinsics=intrinsics,
            generator=torch.Generator(device=args.device).manual_seed(3),
        )
        verdicts[spec] = (
            check_poisson(a, args.k) + f", same seed same draws {torch.equal(a.indices, b.indices)}"
        )
        print(f"{spec}: {verdicts[spec]}")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "device": device,
                    "batch": args.batch,
                    "k": args.k,
                    "source": source,
                    "seconds": rows,
                    "checks": verdicts,
                },
                indent=2,
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
