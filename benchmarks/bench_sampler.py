"""Speed of the geometry-aware sampler next to Open3D's normal estimation, in the same run.

For each 640×480 frame (a real Kinect frame from ../shared/data/rgbd when present, and a
generated synthetic scene) and each thread count (1 and all cores), prints the median time of
every stage (back-projection, normals, reliability, drawing K = 500), of the full pipeline,
and of Open3D's ``estimate_normals`` (KNN 30 and hybrid radius) on the same points, with the
ratio Open3D / full pipeline.

Each thread count runs in a fresh child process, because numba and OpenMP fix their thread
pools at start-up.

    python benchmarks/bench_sampler.py [--repeats 15] [--threads 1,2]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
K = 500


def median_ms(fn, repeats: int) -> float:
    fn()  # warm-up (numba compilation, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def load_frames():
    import geosparse as gs
    from geosparse.io import load_depth
    from geosparse.scenes import generate_scene

    frames = []
    tum = SHARED / "data" / "rgbd" / "tum" / "depth.png"
    if tum.is_file():
        frames.append(("real TUM frame", load_depth(tum, 5000), gs.Intrinsics.preset("tum")))
    else:
        print(f"(real frame {tum} absent: benchmarking the synthetic scene only)")
    scene = generate_scene(0)
    frames.append(("synthetic scene", scene.depth, scene.intrinsics))
    return frames


def measure_frame(name: str, depth, intr, repeats: int) -> dict:
    import numpy as np
    import open3d as o3d

    import geosparse as gs
    from geosparse.reliability import angle_score
    from geosparse.samplers.draws import weighted_without_replacement

    rng = np.random.default_rng(0)
    normals = gs.estimate_normals(depth, intr)
    score = angle_score(normals, 2.0).ravel()
    few = max(3, repeats // 3)
    row = {"frame": name, "valid": int((depth > 0).sum())}
    row["backproject"] = median_ms(lambda: gs.backproject(depth, intr), repeats)
    row["normals"] = median_ms(lambda: gs.estimate_normals(depth, intr), repeats)
    row["reliability"] = median_ms(lambda: angle_score(normals, 2.0), repeats)
    row["draw"] = median_ms(lambda: weighted_without_replacement(score, K, rng), repeats)
    row["pipeline"] = median_ms(lambda: gs.sample(depth, K, intrinsics=intr, rng=rng), repeats)
    row["normals_radius"] = median_ms(lambda: gs.estimate_normals(depth, intr, radius=0.02), few)
    points = gs.backproject(depth, intr)[depth > 0].astype(np.float64)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    knn = o3d.geometry.KDTreeSearchParamKNN(30)
    hybrid = o3d.geometry.KDTreeSearchParamHybrid(radius=0.05, max_nn=30)
    # each run needs a fresh cloud without normals; the copy's own time is subtracted
    copy = median_ms(lambda: o3d.geometry.PointCloud(cloud), repeats)
    row["open3d_knn30"] = median_ms(lambda: o3d.geometry.PointCloud(cloud).estimate_normals(knn), few) - copy
    row["open3d_hybrid"] = median_ms(lambda: o3d.geometry.PointCloud(cloud).estimate_normals(hybrid), few) - copy
    return row


def measure(repeats: int) -> list[dict]:
    return [measure_frame(name, depth, intr, repeats) for name, depth, intr in load_frames()]


def child(threads: int, repeats: int) -> list[dict]:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
    out = subprocess.run(
        [sys.executable, __file__, "--child", "--repeats", str(repeats)],
        env=env, check=True, capture_output=True, text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def report(threads: int, rows: list[dict]) -> None:
    for r in rows:
        print(f"\n{r['frame']} (640x480, {r['valid']} valid pixels), {threads} thread(s), median ms")
        for stage in ("backproject", "normals", "reliability", "draw", "pipeline", "normals_radius",
                      "open3d_knn30", "open3d_hybrid"):
            print(f"  {stage:<16}{r[stage]:9.2f}")
        for peer in ("open3d_knn30", "open3d_hybrid"):
            print(f"  {peer} / full pipeline = {r[peer] / r['pipeline']:.1f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--threads", default=f"1,{os.cpu_count()}")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(args.repeats)))
        return
    for threads in sorted({int(t) for t in args.threads.split(",")}):
        report(threads, child(threads, args.repeats))


if __name__ == "__main__":
    main()
