"""Which sampler should I use? Samplers × K × backends on real and synthetic data, with evidence.

Runs the evaluation harness (resumable: run it again to continue) for every sampler below
against ``uniform`` on

- ``real``: the real Kinect frames of ../shared/data/rgbd (resized and cropped to 304×228 as
  in the Marigold-DC protocol), sampled from the raw depth and evaluated on the raw depth's
  valid pixels (the sampled pixels excluded, since there the completion is the input itself);
- ``synthetic-gt``: synthetic scenes, sampled from and evaluated on the true depth (the paper's
  setting);
- ``synthetic-sensor``: the same scenes, sampled from the simulated Kinect's raw depth and
  evaluated on the true depth (the realistic setting),

and writes ``OUT/report.md`` (tables of the paired change in MAE against uniform with 95%
bootstrap confidence intervals, coverage, error of the sampled input values) and
``OUT/relative_mae.png``. Every evaluation's own folder holds its full report.

    python scripts/sampler_study.py [--out study-output] [--quick]
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import numpy as np

from geosparse.evaluation import EvaluationConfig, run_evaluation
from geosparse.io import atomic_write
from geosparse.viz import new_figure, save_figure

REPO = Path(__file__).resolve().parents[1]
RGBD = REPO.parent / "shared" / "data" / "rgbd"

# β is explicit so that the study's records keep their meaning whatever the package default is
SAMPLERS = (
    "uniform",
    "geometry:beta=2",
    "geometry:beta=1",
    "bernoulli",
    "stratified",
    "stratified:weight=geometry",
    "poisson-disk",
    "poisson-disk:weight=geometry",
    "mixture:lam=0.5",
    "stereo",
)
BACKENDS = ("linear", "colorization")
KS = (100, 200, 300, 500)


def studies(quick: bool) -> dict[str, EvaluationConfig]:
    """The evaluations of the study, by name."""
    frames, size = (4, (160, 120)) if quick else (12, (320, 240))
    common = dict(ks=KS, samplers=SAMPLERS, backends=BACKENDS, figures=0, bootstrap_resamples=5000)
    synthetic = dict(frames=frames, seed=0, width=size[0], height=size[1])
    configs = {
        "synthetic-gt": EvaluationConfig(
            dataset="synthetic", dataset_options={**synthetic, "protocol": "gt"}, seeds=(0,), **common
        ),
        "synthetic-sensor": EvaluationConfig(
            dataset="synthetic", dataset_options={**synthetic, "protocol": "sensor"}, seeds=(0,), **common
        ),
    }
    if RGBD.is_dir():
        # at 304×228 (the Marigold-DC protocol's size) colorization costs ≈ 1 s a frame, 8× less than at VGA
        configs["real"] = EvaluationConfig(
            dataset="rgbd-folder",
            dataset_options={"path": str(RGBD), "protocol": "marigold-dc-nyu"},
            exclude_sampled=True,
            seeds=(0,) if quick else (0, 1, 2),
            **common,
        )
    else:
        print(f"(real frames {RGBD} absent: the study runs on synthetic data only)")
    return configs


def pct(value: float) -> str:
    return "–" if not math.isfinite(value) else f"{value:+.1f}%"


def comparison(summary, backend: str, k: int, sampler: str, metric: str = "mae") -> dict:
    return next(
        c
        for c in summary.comparisons
        if (c["backend"], c["k"], c["sampler"], c["metric"]) == (backend, k, sampler, metric)
    )


def relative_ci(summary, backend, k, sampler) -> tuple[float, float, float, float]:
    """Relative MAE change against uniform, its 95% CI (from the paired CI), and the p-value."""
    c = comparison(summary, backend, k, sampler)
    reference = summary.row(backend, k, c["reference"])["mean_mae"]
    scale = 100.0 / reference
    return c["relative_change_pct"], c["ci_low"] * scale, c["ci_high"] * scale, c["p_value"]


def table(summary, backend: str, has_input_error: bool) -> list[str]:
    head = "| sampler | " + " | ".join(f"ΔMAE K={k} [95% CI]" for k in KS) + " | coverage px (K=100/500)"
    head += " | input MAE m (K=100/500) |" if has_input_error else " |"
    lines = [head, "|" + "---|" * (len(KS) + 2 + has_input_error)]
    for sampler in SAMPLERS:
        cells = []
        for k in KS:
            if sampler == "uniform":
                cells.append(f"{summary.row(backend, k, sampler)['mean_mae']:.3f} m")
                continue
            rel, lo, hi, p = relative_ci(summary, backend, k, sampler)
            mark = "**" if hi < 0 else ""
            cells.append(f"{mark}{pct(rel)}{mark} [{lo:+.1f}, {hi:+.1f}]")
        lo_k, hi_k = summary.row(backend, KS[0], sampler), summary.row(backend, KS[-1], sampler)
        cells.append(f"{lo_k.get('mean_coverage', math.nan):.1f} / {hi_k.get('mean_coverage', math.nan):.1f}")
        if has_input_error:
            cells.append(
                f"{lo_k.get('mean_input_mae', math.nan):.3f} / {hi_k.get('mean_input_mae', math.nan):.3f}"
            )
        lines.append(f"| `{sampler}` | " + " | ".join(cells) + " |")
    return lines


def best_sampler(summary, backend: str) -> tuple[str, float, int]:
    """The sampler with the lowest mean relative MAE over K, and in how many K it is
    significantly better than uniform (CI entirely below 0)."""
    scores = {}
    for sampler in SAMPLERS[1:]:
        rel = [relative_ci(summary, backend, k, sampler) for k in KS]
        scores[sampler] = (float(np.mean([r[0] for r in rel])), sum(r[2] < 0 for r in rel))
    best = min(scores, key=lambda s: scores[s][0])
    return best, *scores[best]


#: Samplers whose mean change exceeds this (%) are left off a panel (and named in its title), so
#: that the differences between the others stay readable.
OFF_SCALE_PCT = 100.0


def plot(summaries: dict, path: Path) -> None:
    names = list(summaries)
    fig = new_figure(5.0 * len(BACKENDS), 3.6 * len(names))
    for i, name in enumerate(names):
        for j, backend in enumerate(BACKENDS):
            ax = fig.add_subplot(len(names), len(BACKENDS), i * len(BACKENDS) + j + 1)
            off_scale = []
            for sampler in SAMPLERS[1:]:
                rel = np.array([relative_ci(summaries[name], backend, k, sampler)[:3] for k in KS])
                if rel[:, 0].mean() > OFF_SCALE_PCT:
                    off_scale.append(f"{sampler} {rel[:, 0].mean():+.0f}%")
                    continue
                ax.errorbar(
                    KS,
                    rel[:, 0],
                    yerr=[rel[:, 0] - rel[:, 1], rel[:, 2] - rel[:, 0]],
                    marker="o",
                    capsize=3,
                    label=sampler,
                )
            ax.axhline(0, color="black", lw=0.8)
            title = f"{name}, {backend}"
            if off_scale:
                title += "\n(off scale: " + ", ".join(off_scale) + ")"
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("K (sparse points)")
            ax.set_ylabel("MAE change vs uniform (%)")
    # one legend for every panel, under them (never over the data); constrained layout
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=7, frameon=False)
    save_figure(fig, path)


def overview(summaries: dict) -> list[str]:
    """One row per sampler: mean MAE change over K per setting, and the K with a CI below 0."""
    settings = [(name, backend) for name in summaries for backend in BACKENDS]
    lines = [
        "| sampler | " + " | ".join(f"{n}, {b}" for n, b in settings) + " |",
        "|" + "---|" * (len(settings) + 1),
    ]
    for sampler in SAMPLERS[1:]:
        cells = []
        for name, backend in settings:
            rel = [relative_ci(summaries[name], backend, k, sampler) for k in KS]
            cells.append(f"{pct(float(np.mean([r[0] for r in rel])))} ({sum(r[2] < 0 for r in rel)})")
        lines.append(f"| `{sampler}` | " + " | ".join(cells) + " |")
    return lines


def report(summaries: dict, configs: dict, out: Path) -> str:
    lines = [
        "# Sampler study",
        "",
        "Paired per-frame change of MAE against `uniform` (negative = better), mean over frames "
        "and seeds, with the 95% bootstrap CI of the paired difference expressed in % of uniform's "
        "MAE; **bold** where the whole CI is below 0. Coverage: mean distance from a valid pixel "
        "to its nearest sample. Input MAE: error of the K sampled values against the truth.",
        "",
        "## Overview",
        "",
        "Mean MAE change against uniform over the four K, and (in brackets) at how "
        "many K the CI lies entirely below 0.",
        "",
        *overview(summaries),
        "",
    ]
    for name, summary in summaries.items():
        cfg = configs[name]
        n_frames = max(r["n_frames"] for r in summary.rows)
        options = {**cfg.dataset_options}
        if "path" in options:  # as the reader of the report would write it, from the repository root
            options["path"] = os.path.relpath(options["path"], REPO)
        lines += [
            f"## {name}",
            "",
            f"dataset `{cfg.dataset}` {options}, "
            f"{n_frames} frames, seeds {list(cfg.seeds)}, exclude_sampled={cfg.exclude_sampled}",
            "",
        ]
        for backend in BACKENDS:
            best, mean_rel, wins = best_sampler(summary, backend)
            lines += [
                f"### backend `{backend}`",
                "",
                *table(summary, backend, name == "synthetic-sensor"),
                "",
                f"Lowest mean MAE: `{best}` ({pct(mean_rel)} on average over K; CI below 0 "
                f"at {wins} of {len(KS)} K).",
                "",
            ]
    lines += ["![relative MAE](relative_mae.png)", ""]
    text = "\n".join(lines)
    with atomic_write(out / "report.md") as tmp:
        tmp.write_text(text)
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="study-output")
    parser.add_argument("--quick", action="store_true", help="fewer, smaller frames (a smoke run)")
    parser.add_argument("--only", help="run only these studies (comma separated)")
    args = parser.parse_args()
    out = Path(args.out)
    configs = studies(args.quick)
    if args.only:
        configs = {k: v for k, v in configs.items() if k in args.only.split(",")}
    summaries = {}
    for name, config in configs.items():
        print(f"== {name}")
        summaries[name] = run_evaluation(config, out / name)
    plot(summaries, out / "relative_mae.png")
    print(report(summaries, configs, out))


if __name__ == "__main__":
    main()
