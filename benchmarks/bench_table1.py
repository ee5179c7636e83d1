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

The slice, per size (``--frames`` synthetic rooms, default 4, and every real frame):

- 304×228: every K and both samplers (10 units a frame per backend, 30 a frame);
- 640×480: K ∈ {100, 300, 500} and both samplers (6 units a frame per backend, 18 a frame);
- ``colorization:solver=direct`` (the figure before the fast solvers) on the K of
  ``--direct-k`` (300) with ``uniform``, on the first ``--direct-frames`` (1) synthetic rooms
  and the real frames named by ``--direct-real`` (``tum``).

Projection, per backend b: a unit costs its completion and its metrics
(``time_complete_s + time_measure_s``), its share of the draw (``time_sample_s`` / the
backends completing it) and its share of the frame (loading and normals / the frame's 30
units); the direct solve's unit gets colorization's shares. The grid's wall time in one process
is 5 000 × the sum over its three backends; the "before" grid replaces ``colorization`` by
``colorization:solver=direct``. The synthetic rooms are then run again with as many worker
processes as the local executor's rule gives a quiet machine (one per CPU, one thread each:
:func:`geosparse.executors.auto_workers`), once the workers are up; that speed-up over one
process gives their projection (the workers' start-up, printed too, is paid once per run:
seconds against the hours of the grid). The default executor's choice on this machine now
(by its idle CPUs, :func:`geosparse.executors.idle_cpus`) is printed with its projection.

Run: ``PYTHONPATH=src python benchmarks/bench_table1.py [--frames 4] [--sizes 304x228 640x480]``.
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
from geosparse.executors import FrameTask, LocalExecutor, auto_workers, idle_cpus, usable_cpus  # noqa: E402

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


def run_warm(cfg: EvaluationConfig, tasks: list[FrameTask], workers: int) -> tuple[float, float, dict]:
    """(seconds to start the workers and run one unit on each, seconds of the run of ``tasks``
    once they are up, the session's description): the steady state of a long run."""
    with LocalExecutor(workers=workers).start(EvaluationJob(cfg)) as session:
        start = time.perf_counter()
        list(session.run([FrameTask(t.position, t.frame_id, t.units[:1]) for t in tasks[:workers]]))
        start_up = time.perf_counter() - start
        start = time.perf_counter()
        records = list(session.run(tasks))
        wall = time.perf_counter() - start
        described = session.describe()
    if any(r["status"] != "ok" for r in records):
        raise SystemExit("units failed in the worker processes")
    return start_up, wall, described


def per_unit_seconds(records: list[dict], frame_seconds: dict[str, float]) -> dict[str, dict]:
    """Backend → the mean seconds of its units' completion, metrics, share of the draw (the
    draw's seconds over the backends completing it) and share of the frame (loading and
    normals over the frame's 30 units of the grid)."""
    backends_per_draw: dict[tuple, int] = {}
    for r in records:
        key = (r["frame"], r["k"], r["sampler"], r["seed"])
        backends_per_draw[key] = backends_per_draw.get(key, 0) + 1
    parts: dict[str, dict[str, list[float]]] = {}
    for r in records:
        draw = (r["frame"], r["k"], r["sampler"], r["seed"])
        mine = parts.setdefault(r["backend"], {"complete": [], "measure": [], "draw": [], "frame": []})
        mine["complete"].append(r["time_complete_s"])
        mine["measure"].append(r["time_measure_s"])
        mine["draw"].append(r["time_sample_s"] / backends_per_draw[draw])
        mine["frame"].append(frame_seconds[r["frame"]] / UNITS_PER_FRAME)
    return {b: {part: float(np.mean(v)) for part, v in p.items()} for b, p in parts.items()}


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
    records, direct_records, frames_time, walls = [], [], {}, {}
    described: dict = {}
    for source in sources(size, args.frames):
        cfg = config(source, ks, SAMPLERS, BACKENDS)
        tasks = tasks_of(source, cfg)
        load = load_seconds(source, cfg)
        mine, wall, _ = run(cfg, tasks, workers=1)
        for r in mine:
            frames_time[f"{source.label}/{r['frame']}"] = r["time_normals_s"] + load
        records += [dict(r, frame=f"{source.label}/{r['frame']}") for r in mine]
        if source.label == "synthetic":  # several frames: the default executor's own choice
            n_units = sum(len(t.units) for t in tasks)
            workers = auto_workers(len(tasks), n_units, usable_cpus())  # a quiet machine's choice
            chosen = auto_workers(len(tasks), n_units, idle_cpus())  # the default's, now
            start_up, default_wall, described = run_warm(cfg, tasks, workers)
            walls = {"one": wall, "default": default_wall, "units": len(mine), "start_up": start_up}
            walls["chosen"], walls["idle"] = chosen, idle_cpus()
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
            f"({len(records)} units, {len(direct_records)} direct)",
            flush=True,
        )
    parts = per_unit_seconds(records, frames_time)
    direct_parts = per_unit_seconds(direct_records, frames_time)[DIRECT]
    # the direct solve's draw and frame shares are those a unit of the grid has (3 backends a draw)
    direct_parts["draw"], direct_parts["frame"] = (
        parts["colorization"]["draw"],
        parts["colorization"]["frame"],
    )
    parts[DIRECT] = direct_parts
    seconds = {b: sum(p.values()) for b, p in parts.items()}
    paired = {r["frame"] for r in direct_records}
    multigrid = [
        r["time_complete_s"]
        for r in records
        if (r["backend"], r["sampler"], r["k"]) == ("colorization", "uniform", args.direct_k)
        and r["frame"] in paired
    ]
    print(
        f"  slice: {len(records)} units ({len(records) // len(BACKENDS)} per backend), "
        f"{len(direct_records)} of {DIRECT}"
    )
    print("  backend (seconds a unit)      complete  measure   draw    frame |  total  units/s | 5 000 units")
    for backend in (*BACKENDS, DIRECT):
        p = parts[backend]
        print(
            f"  {backend:28s} {p['complete']:8.3f} {p['measure']:8.3f} {p['draw']:7.3f} {p['frame']:7.3f} | "
            f"{seconds[backend]:6.3f} {1 / seconds[backend]:8.2f} | {hours(5000 * seconds[backend])}"
        )
    print(
        f"  completion on the same units: colorization {np.mean(multigrid):.3f} s, "
        f"direct {parts[DIRECT]['complete']:.3f} s ({parts[DIRECT]['complete'] / np.mean(multigrid):.1f}x)"
    )
    before = 5000 * (seconds["linear"] + seconds["learned"] + seconds[DIRECT])
    now_one = 5000 * sum(seconds[b] for b in BACKENDS)
    speedup = walls["one"] / walls["default"]
    now_workers = now_one / speedup
    print(f"  full grid (15 000 units), before (direct solve, one process): {hours(before)}")
    print(
        f"  full grid now, one process:                                  {hours(now_one)}  "
        f"({before / now_one:.1f}x)"
    )
    print(
        f"  full grid now, {described.get('workers')} worker processes x 1 thread:              "
        f"{hours(now_workers)}  ({before / now_workers:.1f}x)"
    )
    now_default = now_one if walls["chosen"] == 1 else now_workers
    print(
        f"  the default local executor now: {walls['chosen']} worker(s) ({walls['idle']} idle CPU(s) "
        f"by the load average): {hours(now_default)}  ({before / now_default:.1f}x)"
    )
    print(
        f"  on the {walls['units']} units of the synthetic rooms: one process {walls['one']:.1f} s, "
        f"{described.get('workers')} warm workers {walls['default']:.1f} s ({speedup:.2f}x); "
        f"starting them (and one unit each) {walls['start_up']:.1f} s, once per run",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--frames", type=int, default=4, help="synthetic rooms per size (enough units for worker processes)"
    )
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
