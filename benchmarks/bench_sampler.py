"""Speed of the geometry-aware sampler next to Open3D's normal estimation, in the same run.

For each 640×480 frame (a real Kinect frame from ../shared/data/rgbd when present, and a
generated synthetic scene) and each thread count (1 and all cores), times every stage of the
paper's ``geometry`` pipeline: validation, back-projection, normals, reliability, the
geometry weights (all of those: ``reliability(depth)``), the draw of K = 500, the pipeline
with the whole normal map (weights + draw), the full pipeline as ``sample(depth, 500)`` runs
it (normals only at the pixels it proposes), radius-mode normals (ρ = 2 cm), and Open3D's
``estimate_normals`` (KNN 30 and hybrid radius) on the same points, with the ratios
Open3D KNN 30 / stage. Medians and minima over the repeats: on a shared machine the minimum
is the better estimate of the cost, the median of what a run sees.

Then times the whole command ``geosparse sample`` on one frame (warm: one run first, so
that numba's cache is filled), next to the interpreter alone and the imports it needs.

Each thread count runs in a fresh child process, because numba and OpenMP fix their thread
pools at start-up.

    python benchmarks/bench_sampler.py [--repeats 30] [--threads 1,2] [--command-repeats 10]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
TUM = SHARED / "data" / "rgbd" / "tum" / "depth.png"
K = 500
STAGES = [
    ("validation", "as_depth (finite, non-negative float32)"),
    ("backproject", "back-projection"),
    ("normals", "estimate_normals, 5x5 window"),
    ("reliability", "cos theta from the normals"),
    ("weights", "reliability(depth): the four above"),
    ("draw", f"weighted draw of K = {K}"),
    ("pipeline_map", "the weights + the draw: the pipeline with the whole normal map"),
    ("pipeline", f"sample(depth, {K}): normals only at the proposed pixels"),
    ("normals_radius", "estimate_normals, radius 2 cm"),
    ("open3d_knn30", "Open3D estimate_normals, KNN 30"),
    ("open3d_hybrid", "Open3D estimate_normals, hybrid 5 cm / 30"),
]


def timings_ms(fn, repeats: int) -> tuple[float, float]:
    """(median, minimum) wall time of ``fn`` in ms, after one warm-up call."""
    fn()  # warm-up (numba compilation or cache loading, first-touch of memory)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times), 1e3 * min(times)


def load_frames():
    import geosparse as gs
    from geosparse.io import load_depth
    from geosparse.scenes import generate_scene

    frames = []
    if TUM.is_file():
        frames.append(("real TUM frame", load_depth(TUM, 5000), gs.Intrinsics.preset("tum")))
    else:
        print(f"(real frame {TUM} absent: benchmarking the synthetic scene only)")
    scene = generate_scene(0)
    frames.append(("synthetic scene", scene.depth, scene.intrinsics))
    return frames


def measure_frame(name: str, depth, intr, repeats: int) -> dict:
    import numpy as np
    import open3d as o3d

    import geosparse as gs
    from geosparse.geometry import angle_score
    from geosparse.samplers.draws import weighted_without_replacement
    from geosparse.validation import as_depth

    rng = np.random.default_rng(0)
    normals = gs.estimate_normals(depth, intr)
    score = angle_score(normals).ravel()
    few = max(3, repeats // 5)
    row = {"frame": name, "valid": int((depth > 0).sum())}
    row["validation"] = timings_ms(lambda: as_depth(depth, allow_nonfinite=True), repeats)
    row["backproject"] = timings_ms(lambda: gs.backproject(depth, intr), repeats)
    row["normals"] = timings_ms(lambda: gs.estimate_normals(depth, intr), repeats)
    row["reliability"] = timings_ms(lambda: angle_score(normals), repeats)
    row["weights"] = timings_ms(lambda: gs.reliability(depth, intr), repeats)
    row["draw"] = timings_ms(lambda: weighted_without_replacement(score, K, rng), repeats)
    row["pipeline_map"] = timings_ms(
        lambda: weighted_without_replacement(gs.reliability(depth, intr), K, rng), repeats
    )
    row["pipeline"] = timings_ms(lambda: gs.sample(depth, K, intrinsics=intr, rng=rng), repeats)
    row["normals_radius"] = timings_ms(lambda: gs.estimate_normals(depth, intr, radius=0.02), few)
    points = gs.backproject(depth, intr)[depth > 0].astype(np.float64)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    knn = o3d.geometry.KDTreeSearchParamKNN(30)
    hybrid = o3d.geometry.KDTreeSearchParamHybrid(radius=0.05, max_nn=30)
    # each run needs a fresh cloud without normals; the copy's own time is subtracted
    copy = timings_ms(lambda: o3d.geometry.PointCloud(cloud), repeats)
    for key, param in (("open3d_knn30", knn), ("open3d_hybrid", hybrid)):
        median, minimum = timings_ms(lambda p=param: o3d.geometry.PointCloud(cloud).estimate_normals(p), few)
        row[key] = (median - copy[0], minimum - copy[1])
    return row


def child(threads: int, repeats: int) -> list[dict]:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
    out = subprocess.run(
        [sys.executable, __file__, "--child", "--repeats", str(repeats)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def report(threads: int, rows: list[dict]) -> None:
    for r in rows:
        peer = r["open3d_knn30"]
        print(f"\n{r['frame']} (640x480, {r['valid']} valid pixels), {threads} thread(s)")
        print(f"  {'stage':<16}{'median ms':>10}{'min ms':>9}   {'KNN30/stage':>11}  what")
        for stage, what in STAGES:
            median, minimum = r[stage]
            print(f"  {stage:<16}{median:10.2f}{minimum:9.2f}   {peer[0] / median:10.1f}x  {what}")
        for stage, label in (
            ("pipeline", "full pipeline"),
            ("pipeline_map", "pipeline with the whole normal map"),
        ):
            print(
                f"  Open3D KNN 30 / {label}: {peer[0] / r[stage][0]:.0f}x (medians), "
                f"{peer[1] / r[stage][1]:.0f}x (minima)"
            )


# ----------------------------------------------------------------------------- whole command
def run_timed(argv, env) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(argv, env=env, check=True, capture_output=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def command_timings(repeats: int) -> None:
    import numpy as np

    from geosparse.scenes import generate_scene

    with tempfile.TemporaryDirectory() as tmp:
        if TUM.is_file():
            depth_args = ["--depth", str(TUM), "--depth-scale", "5000", "--intrinsics", "tum"]
        else:
            scene = generate_scene(0)
            np.save(Path(tmp) / "depth.npy", scene.depth)
            i = scene.intrinsics
            depth_args = [
                "--depth",
                str(Path(tmp) / "depth.npy"),
                "--intrinsics",
                f"{i.fx},{i.fy},{i.cx},{i.cy}",
            ]
        sample = [
            sys.executable,
            "-m",
            "geosparse",
            "sample",
            *depth_args,
            "-k",
            str(K),
            "--seed",
            "0",
            "--out",
            str(Path(tmp) / "sparse.npy"),
        ]
        commands = [
            ("python -c pass", [sys.executable, "-c", "pass"]),
            ("import numpy", [sys.executable, "-c", "import numpy"]),
            ("import numba", [sys.executable, "-c", "import numba"]),
            ("import geosparse", [sys.executable, "-c", "import geosparse"]),
            ("geosparse sample (default sampler)", sample),
            ("geosparse sample --sampler geometry", [*sample, "--sampler", "geometry"]),
        ]
        env = dict(os.environ)
        print(f"\nwhole command, one VGA frame, {repeats} runs each after a warm-up run (seconds)")
        print(f"  {'command':<38}{'median wall':>12}{'min wall':>10}{'median CPU':>12}")
        for label, argv in commands:
            run_timed(argv, env)
            walls, cpus = zip(*(run_timed(argv, env) for _ in range(repeats)))
            print(
                "  "
                f"{label:<38}{statistics.median(walls):12.3f}{min(walls):10.3f}{statistics.median(cpus):12.3f}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--threads", default=f"1,{os.cpu_count()}")
    parser.add_argument(
        "--command-repeats", type=int, default=10, help="runs of each whole command (0: skip)"
    )
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(args.repeats)))
        return
    print(
        "Times are wall-clock and noisy on a shared machine: compare the minima, and ratios "
        "taken within one run."
    )
    for threads in sorted({int(t) for t in args.threads.split(",")}):
        report(threads, child(threads, args.repeats))
    if args.command_repeats:
        command_timings(args.command_repeats)


def measure(repeats: int) -> list[dict]:
    return [measure_frame(name, depth, intr, repeats) for name, depth, intr in load_frames()]


if __name__ == "__main__":
    main()
