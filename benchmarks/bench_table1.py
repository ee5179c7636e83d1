"""Units per second of the Table-1 grid through the evaluation harness, and its projected wall time.

The grid: 500 frames × K ∈ {100, 200, 300, 400, 500} × 2 samplers (``uniform``, ``geometry``)
× 3 backends (``linear``, ``colorization``, ``learned``) = 15 000 units, one seed. This script
runs a slice of it through the runner (:class:`geosparse.evaluation.runner.EvaluationJob`, as
``geosparse evaluate`` does: the frame loaded and its normals computed once, each draw
completed by every backend, the metrics of every record) and projects the full grid from the
seconds the records hold, at 304×228 and at 640×480, on

- synthetic rooms (``synthetic``, protocol ``gt``: dense depth, as NYU's filled maps), and
- the real frames of ../shared/data/rgbd (``rgbd-folder``, raw depth with holes; protocol
  ``marigold-dc-nyu`` for 304×228, ``full`` for 640×480), when present.

The slice, per size (``--frames`` synthetic rooms, every real frame):

- 304×228: every K and both samplers (10 units a frame per backend);
- 640×480: K ∈ {100, 300, 500} and both samplers (6 units a frame per backend);
- ``colorization:solver=direct`` (the figure before the fast solvers) on fewer units, the
  K of ``--direct-k`` with ``uniform``, on the first ``--direct-frames`` frames of each size.

Projection, per backend b: a unit costs its completion and its metrics
(``time_complete_s + time_measure_s``), its share of the draw (``time_sample_s`` / the
backends completing it) and its share of the frame (loading and normals / the frame's 30
units). The grid's wall time in one process is 5 000 × the sum over its three backends; the
"before" grid replaces ``colorization`` by ``colorization:solver=direct``. The slice is then run
again with the local executor's default (worker processes, one thread each, when the run is
large enough: :func:`geosparse.executors.auto_workers`), whose measured speed-up over one
process gives the default's projection.

Run: ``PYTHONPATH=src python benchmarks/bench_table1.py [--frames 2] [--direct-frames 2]``.
BLAS, OpenMP and numba are pinned to one thread in this process before they load (the worker
processes get one each); a few minutes on a 2-core machine.
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from geosparse.datasets import open_dataset  # noqa: E402
from geosparse.evaluation import EvaluationConfig  # noqa: E402
from geosparse.evaluation.runner import EvaluationJob  # noqa: E402
from geosparse.executors import FrameTask, LocalExecutor, usable_cpus  # noqa: E402

RGBD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"
GRID_FRAMES, GRID_KS, SAMPLERS = 500, (100, 200, 300, 400, 500), ("uniform", "geometry")
BACKENDS = ("linear", "colorization", "learned")
DIRECT = "colorization:solver=direct"
UNITS_PER_FRAME = len(GRID_KS) * len(SAMPLERS) * len(BACKENDS)
SIZES = {
    "304x228": ((304, 228), "marigold-dc-nyu", GRID_KS),
    "640x480": ((640, 480), "full", (100, 300, 500)),
}


@dataclass
class Source:
    """One dataset of the slice: its reader options and its frames' positions."""

    label: str
    dataset: str
    options: dict
    positions: list[int]


def sources(size: str, n_synthetic: int) -> list[Source]:
    (w, h), protocol, _ = SIZES[size]
    out = [
        Source(
            "synthetic",
            "synthetic",
            {"frames": n_synthetic, "protocol": "gt", "width": w, "height": h},
            list(range(n_synthetic)),
        )
    ]
    for folder in sorted(p for p in RGBD.iterdir() if p.is_dir()) if RGBD.is_dir() else []:
        out.append(Source(folder.name, "rgbd-folder", {"path": str(folder), "protocol": protocol}, [0]))
    return out


def config(source: Source, ks, samplers, backends) -> EvaluationConfig:
    return EvaluationConfig(
        dataset=source.dataset,
        dataset_options=source.options,
        ks=tuple(ks),
        samplers=tuple(samplers),
        backends=tuple(backends),
        seeds=(0,),
        plots=False,
        progress=False,
    )


def tasks_of(source: Source, cfg: EvaluationConfig) -> list[FrameTask]:
    from geosparse.evaluation.units import frame_units

    dataset = open_dataset(cfg.dataset, **cfg.dataset_options)
    out = []
    for position in source.positions:
        frame_id = dataset.ids[position] if hasattr(dataset, "ids") else dataset[position].id
        out.append(FrameTask(position, frame_id, tuple(frame_units(frame_id, cfg))))
    return out


def run(cfg: EvaluationConfig, tasks: list[FrameTask], workers: int | None) -> tuple[list[dict], float, dict]:
    """(records, wall seconds of the run after the workers opened, the session's description)."""
    with LocalExecutor(workers=workers).start(EvaluationJob(cfg)) as session:
        start = time.perf_counter()
        records = list(session.run(tasks))
        wall = time.perf_counter() - start
        described = session.describe()
    failed = [r for r in records if r["status"] != "ok"]
    if failed:
        raise SystemExit(f"{len(failed)} units failed, e.g. {failed[0].get('error')}")
    return records, wall, described


def per_unit_seconds(records: list[dict], frame_seconds: dict[str, float]) -> tuple[dict, float]:
    """(backend → mean seconds of its units' own work: completion and metrics; the mean share
    of a unit in its draw and its frame: the draw's seconds over the backends completing it,
    the frame's over its 30 units of the grid)."""
    backends_per_draw: dict[tuple, int] = {}
    for r in records:
        key = (r["frame"], r["k"], r["sampler"], r["seed"])
        backends_per_draw[key] = backends_per_draw.get(key, 0) + 1
    own: dict[str, list[float]] = {}
    shares = []
    for r in records:
        draw = (r["frame"], r["k"], r["sampler"], r["seed"])
        shares.append(
            r["time_sample_s"] / backends_per_draw[draw] + frame_seconds[r["frame"]] / UNITS_PER_FRAME
        )
        own.setdefault(r["backend"], []).append(r["time_complete_s"] + r["time_measure_s"])
    return {b: float(np.mean(v)) for b, v in own.items()}, float(np.mean(shares))


def frame_seconds(records: list[dict]) -> dict[str, float]:
    """Frame → its normals' seconds (recorded) plus the time to load it (timed here)."""
    return {r["frame"]: r["time_normals_s"] for r in records}


def load_seconds(source: Source, cfg: EvaluationConfig) -> float:
    dataset = open_dataset(cfg.dataset, **cfg.dataset_options)
    start = time.perf_counter()
    for position in source.positions:
        dataset[position]
    return (time.perf_counter() - start) / len(source.positions)


def hours(seconds: float) -> str:
    return f"{seconds / 3600:6.2f} h"


def bench_size(size: str, args) -> None:
    _, _, ks = SIZES[size]
    print(f"\n=== {size}: K {list(ks)} x {list(SAMPLERS)} x {list(BACKENDS)}; ", end="")
    print(f"{DIRECT}: K {args.direct_k} uniform ===")
    records, direct_records, frames_time = [], [], {}
    walls = {"one": 0.0, "default": 0.0}
    described: dict = {}
    for source in sources(size, args.frames):
        cfg = config(source, ks, SAMPLERS, BACKENDS)
        tasks = tasks_of(source, cfg)
        load = load_seconds(source, cfg)
        mine, wall, _ = run(cfg, tasks, workers=1)
        walls["one"] += wall
        _, wall, described = run(cfg, tasks, workers=None)
        walls["default"] += wall
        for r in mine:
            frames_time[f"{source.label}/{r['frame']}"] = r["time_normals_s"] + load
        records += [dict(r, frame=f"{source.label}/{r['frame']}") for r in mine]
        n_direct = (
            args.direct_frames if source.label == "synthetic" else int(source.label in args.direct_real)
        )
        if n_direct:
            d_source = Source(source.label, source.dataset, source.options, source.positions[:n_direct])
            d_cfg = config(d_source, (args.direct_k,), ("uniform",), (DIRECT,))
            d_records, _, _ = run(d_cfg, tasks_of(d_source, d_cfg), workers=1)
            direct_records += [dict(r, frame=f"{source.label}/{r['frame']}") for r in d_records]
        print(
            f"  {source.label:10s} {len(tasks)} frame(s) done "
            f"({len(records)} units, {len(direct_records)} direct)"
        )
    own, share = per_unit_seconds(records, frames_time)
    seconds = {b: own[b] + share for b in BACKENDS}
    direct = float(np.mean([r["time_complete_s"] + r["time_measure_s"] for r in direct_records])) + share
    paired = {r["frame"] for r in direct_records}
    multigrid = [
        r["time_complete_s"]
        for r in records
        if (r["backend"], r["sampler"], r["k"]) == ("colorization", "uniform", args.direct_k)
        and r["frame"] in paired
    ]
    direct_complete = float(np.mean([r["time_complete_s"] for r in direct_records]))
    print(
        f"  slice: {len(records)} units ({len(records) // len(BACKENDS)} per backend), "
        f"{len(direct_records)} direct"
    )
    print("  backend                         s/unit   units/s   its 5 000 units of the grid, one process")
    for backend in BACKENDS:
        print(
            f"  {backend:30s} {seconds[backend]:7.3f}  {1 / seconds[backend]:8.2f}   "
            f"{hours(5000 * seconds[backend])}"
        )
    print(f"  {DIRECT:30s} {direct:7.3f}  {1 / direct:8.2f}   {hours(5000 * direct)}")
    print(
        f"  completion alone on the direct solve's units: colorization {np.mean(multigrid):.3f} s, "
        f"direct {direct_complete:.3f} s ({direct_complete / np.mean(multigrid):.1f}x)"
    )
    before = 5000 * (seconds["linear"] + seconds["learned"] + direct)
    now_one = 5000 * sum(seconds.values())
    speedup = walls["one"] / walls["default"]
    now_default = now_one / speedup
    print(f"  full grid (15 000 units), before: direct solve, one process       {hours(before)}")
    print(
        f"  full grid now, one process                                       {hours(now_one)}  "
        f"({before / now_one:.1f}x)"
    )
    print(
        f"  full grid now, default local executor ({described.get('workers')} worker(s) x "
        f"{described.get('threads_per_worker') or 1} thread): {hours(now_default)}  "
        f"({before / now_default:.1f}x)"
    )
    print(
        f"  slice wall time: one process {walls['one']:.1f} s, default executor {walls['default']:.1f} s "
        f"({speedup:.2f}x)",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2, help="synthetic rooms per size")
    parser.add_argument("--direct-frames", type=int, default=1, help="synthetic rooms with the direct solve")
    parser.add_argument(
        "--direct-real", nargs="*", default=["tum"], help="real frames (folder names) with the direct solve"
    )
    parser.add_argument("--direct-k", type=int, default=300, help="K of the direct solve's units")
    parser.add_argument("--sizes", nargs="+", default=list(SIZES), choices=list(SIZES))
    args = parser.parse_args()
    print(
        f"{usable_cpus()} CPU(s); this process and each worker process at one thread "
        f"(OMP/OpenBLAS/MKL/numba); real frames: {'yes' if RGBD.is_dir() else 'no (../shared absent)'}"
    )
    for size in args.sizes:
        bench_size(size, args)


if __name__ == "__main__":
    main()
