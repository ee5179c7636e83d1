"""Do the fast samplers sample as well as the ones they replaced? Paired comparisons on the study's data.

For each pair (the implementation before the weighted urn, from ``legacy_samplers.py``, as the
reference; the package's implementation) the evaluation harness runs both on the data of the
sampler study (``scripts/sampler_study.py``), with its seeds: ``synthetic-gt`` and
``synthetic-sensor`` (12 synthetic rooms at 320×240, seed 0) and ``real`` (the real Kinect
frames of ../shared/data/rgbd at 304×228, sampled pixels left out of the metrics, seeds 0–2),
K ∈ {100, 200, 300, 500}, the ``linear`` and ``colorization`` backends. It writes ``OUT/report.md``: per
setting and K the
paired change of completion MAE (new − old, in % of old's MAE) with its 95 % bootstrap CI, and
the paired change of the coverage distance (mean pixel distance from a valid pixel to its
nearest sample) with its CI. Resumable: run it again to continue.

    python benchmarks/sampler_quality.py [--out quality-output] [--quick] [--seeds 0 1 2] [--only real]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import legacy_samplers  # noqa: F401  (registers stratified-old and poisson-disk-old)
import numpy as np

from geosparse.evaluation import EvaluationConfig, run_evaluation
from geosparse.evaluation.report import per_frame_values
from geosparse.evaluation.runner import RESULTS_FILE, ResultsStore
from geosparse.evaluation.statistics import paired_bootstrap_ci
from geosparse.io import atomic_write

RGBD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"
PAIRS = {
    "poisson-disk:weight=geometry": "poisson-disk-old:weight=geometry",
    "poisson-disk": "poisson-disk-old",
    "stratified:weight=geometry": "stratified-old:weight=geometry",
}
BACKENDS = ("linear", "colorization")
KS = (100, 200, 300, 500)


def settings(quick: bool) -> dict[str, tuple[str, dict, bool, tuple[int, ...]]]:
    """Setting name → (dataset, options, exclude_sampled, seeds), as in the sampler study."""
    frames, size = (3, (160, 120)) if quick else (12, (320, 240))
    synthetic = dict(frames=frames, seed=0, width=size[0], height=size[1])
    found = {
        "synthetic-gt": ("synthetic", {**synthetic, "protocol": "gt"}, False, (0,)),
        "synthetic-sensor": ("synthetic", {**synthetic, "protocol": "sensor"}, False, (0,)),
    }
    if RGBD.is_dir():
        found["real"] = ("rgbd-folder", {"path": str(RGBD), "protocol": "marigold-dc-nyu"}, True, (0, 1, 2))
    else:
        print(f"(real frames {RGBD} absent: synthetic data only)")
    return found


def paired_percent(records, backend, k, new, old, metric) -> tuple[float, float, float, int]:
    """Mean paired change new − old of ``metric`` in % of old's mean, its 95 % CI, and n."""
    a = per_frame_values(records, backend, k, new, metric)
    b = per_frame_values(records, backend, k, old, metric)
    common = sorted(a.keys() & b.keys())
    if not common:
        return math.nan, math.nan, math.nan, 0
    reference = float(np.mean([b[f] for f in common]))
    mean, low, high = paired_bootstrap_ci([a[f] for f in common], [b[f] for f in common], n_resamples=5000)
    return 100 * mean / reference, 100 * low / reference, 100 * high / reference, len(common)


def cell(values) -> str:
    mean, low, high, _ = values
    mark = "**" if low > 0 or high < 0 else ""
    return f"{mark}{mean:+.1f}%{mark} [{low:+.1f}, {high:+.1f}]"


def report_lines(name: str, new: str, old: str, records) -> list[str]:
    lines = [
        f"### {name}: against `{old}`, seeds {sorted({r['seed'] for r in records})}",
        "",
        "| K | " + " | ".join(f"ΔMAE {b}" for b in BACKENDS) + " | Δcoverage | frames |",
        "|---|" + "---|" * (len(BACKENDS) + 2),
    ]
    for k in KS:
        mae = [paired_percent(records, b, k, new, old, "mae") for b in BACKENDS]
        coverage = paired_percent(records, BACKENDS[0], k, new, old, "coverage")
        lines.append(
            f"| {k} | " + " | ".join(cell(m) for m in mae) + f" | {cell(coverage)} | {coverage[3]} |"
        )
    return lines + [""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("quality-output"))
    parser.add_argument("--quick", action="store_true", help="3 small frames per synthetic setting")
    parser.add_argument("--seeds", type=int, nargs="+", help="the same seeds for every setting")
    parser.add_argument("--only", help="run only these settings (comma separated)")
    args = parser.parse_args()
    found = settings(args.quick)
    if args.only:
        found = {name: v for name, v in found.items() if name in args.only.split(",")}
    lines = [
        "# Fast samplers against the implementations they replaced",
        "",
        "Paired per-frame change (new − old, mean over frames of the per-frame mean over seeds) "
        "in % of the old implementation's mean, with the 95 % bootstrap CI of the paired "
        "difference; **bold** where the CI excludes 0. Coverage: mean distance in pixels from a "
        "valid pixel to its nearest sample.",
        "",
    ]
    for new, old in PAIRS.items():  # the samplers whose law changed first
        lines += [f"## `{new}`", ""]
        for name, (dataset, options, exclude, seeds) in found.items():
            config = EvaluationConfig(
                dataset=dataset,
                dataset_options=options,
                ks=KS,
                samplers=(old, new),
                backends=BACKENDS,
                seeds=tuple(args.seeds or seeds),
                exclude_sampled=exclude,
                figures=0,
                plots=False,
                bootstrap_resamples=2000,
            )
            out = args.out / name / new.replace(":", "_").replace("=", "-")
            print(f"== {name}: {new} vs {old}")
            run_evaluation(config, out)
            records = [r for r in ResultsStore(out / RESULTS_FILE).records() if r["seed"] in config.seeds]
            lines += report_lines(name, config.samplers[1], config.samplers[0], records)
    text = "\n".join(lines)
    args.out.mkdir(parents=True, exist_ok=True)
    with atomic_write(args.out / "report.md") as tmp:
        tmp.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
