"""Instructions per call of the geometry pipeline's stages, counted by valgrind's callgrind:
a measure that, unlike time, does not depend on what else the machine is running.

One child process runs under callgrind; after a warm-up call of every stage it calls each
stage N times between two callgrind client requests (a tiny C helper built here with ``cc``,
which needs valgrind's headers), so start-up, imports and numba's cache loading are not
counted. valgrind cannot execute AVX-512, so numba compiles for ``--cpu`` (default haswell:
AVX2 and FMA) into a cache folder of its own; the counts are those of that code. To compare
two versions, run this script with each of them importable (e.g. ``PYTHONPATH=other/src``).

    python benchmarks/count_instructions.py [--calls 3] [--stages normals,weights,pipeline]
"""

from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
TUM = SHARED / "data" / "rgbd" / "tum" / "depth.png"
HASWELL = (
    "+64bit,+avx,+avx2,+bmi,+bmi2,+cmov,+cx16,+f16c,+fma,+fsgsbase,+lzcnt,+mmx,+movbe,+pclmul,"
    "+popcnt,+rdrnd,+sahf,+sse,+sse2,+sse3,+sse4.1,+sse4.2,+ssse3,+xsave,+xsaveopt"
)
MARKER_C = (
    "#include <valgrind/callgrind.h>\nvoid mark(const char *label) { CALLGRIND_DUMP_STATS_AT(label); }\n"
)
STAGES = ["validation", "normals", "reliability", "weights", "draw", "pipeline", "normals_radius"]


def stage_functions():
    import numpy as np

    import geosparse as gs
    from geosparse.geometry import angle_score
    from geosparse.io import load_depth
    from geosparse.samplers.draws import weighted_without_replacement
    from geosparse.scenes import generate_scene
    from geosparse.validation import as_depth

    if TUM.is_file():
        depth, intr = load_depth(TUM, 5000), gs.Intrinsics.preset("tum")
    else:
        scene = generate_scene(0)
        depth, intr = scene.depth, scene.intrinsics
    rng = np.random.default_rng(0)
    normals = gs.estimate_normals(depth, intr)
    score = angle_score(normals).ravel()
    return {
        "validation": lambda: as_depth(depth, allow_nonfinite=True),
        "normals": lambda: gs.estimate_normals(depth, intr),
        "reliability": lambda: angle_score(normals),
        "weights": lambda: gs.reliability(depth, intr),
        "draw": lambda: weighted_without_replacement(score, 500, rng),
        "pipeline": lambda: gs.sample(depth, 500, intrinsics=intr, rng=rng),
        "normals_radius": lambda: gs.estimate_normals(depth, intr, radius=0.02),
    }


def child(marker: str | None, stages: list[str], calls: int) -> None:
    functions = stage_functions()
    mark = ctypes.CDLL(marker).mark if marker else (lambda label: None)
    for name in stages:
        functions[name]()
    mark(b"warm-up")
    for name in stages:
        for _ in range(calls):
            functions[name]()
        mark(name.encode())


def build_marker(folder: Path) -> Path:
    compiler = shutil.which("cc") or shutil.which("gcc")
    if not compiler or shutil.which("valgrind") is None:
        sys.exit("error: needs valgrind and a C compiler (apt-get install valgrind gcc)")
    source = folder / "mark.c"
    source.write_text(MARKER_C)
    library = folder / "libmark.so"
    built = subprocess.run(
        [compiler, "-O1", "-shared", "-fPIC", "-o", str(library), str(source)], capture_output=True, text=True
    )
    if built.returncode:
        sys.exit(
            "error: could not build the callgrind marker (are valgrind's headers "
            f"installed?):\n{built.stderr}"
        )
    return library


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=3, help="calls of each stage that are counted")
    parser.add_argument("--stages", default=",".join(STAGES), help=f"comma-separated, of {', '.join(STAGES)}")
    parser.add_argument(
        "--cpu", default="haswell", help="LLVM CPU numba compiles for (valgrind runs no AVX-512)"
    )
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--marker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    stages = [s.strip() for s in args.stages.split(",") if s.strip()]
    unknown = sorted(set(stages) - set(STAGES))
    if unknown:
        sys.exit(f"error: unknown stages {unknown}; choose from {', '.join(STAGES)}")
    if args.child:
        child(args.marker, stages, args.calls)
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        marker = build_marker(folder)
        env = dict(
            os.environ,
            NUMBA_CPU_NAME=args.cpu,
            NUMBA_CPU_FEATURES=HASWELL if args.cpu == "haswell" else "",
            NUMBA_NUM_THREADS="1",
            OMP_NUM_THREADS="1",
            PYTHONHASHSEED="0",
            NUMBA_CACHE_DIR=str(Path(tempfile.gettempdir()) / f"geosparse-numba-{args.cpu}"),
        )
        command = [
            sys.executable,
            __file__,
            "--child",
            "--stages",
            ",".join(stages),
            "--calls",
            str(args.calls),
        ]
        # fill numba's cache for that CPU outside valgrind, where compiling is 50x faster
        subprocess.run(command, env=env, check=True)
        out = folder / "callgrind.out"
        subprocess.run(
            [
                "valgrind",
                "--tool=callgrind",
                f"--callgrind-out-file={out}",
                *command,
                "--marker",
                str(marker),
            ],
            env=env,
            check=True,
            capture_output=True,
        )
        counts = {}
        for dump in folder.glob("callgrind.out.*"):
            text = dump.read_text(errors="replace")
            label = next(
                (
                    line.split("Client Request: ", 1)[1]
                    for line in text.splitlines()
                    if line.startswith("desc: Trigger: Client Request: ")
                ),
                None,
            )
            total = next(int(line.split()[1]) for line in text.splitlines() if line.startswith("totals:"))
            if label in stages:
                counts[label] = total / args.calls
    print(f"instructions per call (callgrind, numba code for {args.cpu}, 1 thread, {args.calls} calls each)")
    for name in stages:
        print(f"  {name:<16}{counts[name] / 1e6:10.1f} M")


if __name__ == "__main__":
    main()
