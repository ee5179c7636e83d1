"""The learned study: with a learned completion model, does realistic sampling help — at test
time, in training, or both?

1. Trains one network per training setting (``TRAINING``: uniform, the paper's geometry
   sampler, reliability-weighted Poisson-disk, uniform on the simulated Kinect's raw depth, and
   the mixture the shipped model uses) with the same budget (:func:`geosparse.learn.train`).
2. Evaluates every network, the shipped ``learned`` model, ``linear`` and ``colorization``
   under every test sampler (``TEST_SAMPLERS``), K ∈ {100, 200, 300, 500}, with the evaluation
   harness on held-out synthetic scenes (dataset seed 0; training used seed 1, validation
   seed 2) under the ``gt`` and ``sensor`` protocols, and on real frames, sampled pixels
   excluded: the three of ../shared/data/rgbd (raw depth) under Marigold-DC's 304×228 protocol
   and at their native 640×480, and the eleven of ../shared/data/rgbd-val at 304×228.
3. Writes ``OUT/report.md`` (training runs; MAE tables; test sampler against uniform per model;
   the train × test mismatch matrix; learned against the interpolators with paired CIs) and
   ``OUT/mismatch.png``.

Resumable: a finished training run is skipped (an unfinished one continues from its last
checkpoint), and the harness skips finished evaluation units; run the same command again.

    python scripts/learned_study.py [--out study-learned] [--quick | --budget STEPS] [--only NAMES]
        [--train-only NAMES] [--cache DIR]
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from learned_bars import bar_rows

from geosparse.evaluation import EvaluationConfig, run_evaluation
from geosparse.evaluation.runner import RESULTS_FILE, ResultsStore
from geosparse.io import atomic_write
from geosparse.learn import TrainConfig, read_checkpoint, train
from geosparse.viz import new_figure, save_figure

REPO = Path(__file__).resolve().parents[1]
RGBD = REPO.parent / "shared" / "data" / "rgbd"
RGBD_VAL = REPO.parent / "shared" / "data" / "rgbd-val"
#: The real evaluations: name → (folder, protocol).
REAL = {
    "real": (RGBD, "marigold-dc-nyu"),
    "real-640x480": (RGBD, "full"),
    "real-val": (RGBD_VAL, "marigold-dc-nyu"),
}

# β is explicit so that the records keep their meaning whatever the package default is
GEOMETRY = "geometry:beta=1"
POISSON_GEOMETRY = "poisson-disk:weight=geometry"
#: Training settings: name → samplers (a mixture when several) and protocols.
TRAINING = {
    "uniform": (("uniform",), ("gt",)),
    "geometry": ((GEOMETRY,), ("gt",)),
    "poisson-disk-geometry": ((POISSON_GEOMETRY,), ("gt",)),
    "sensor-uniform": (("uniform",), ("sensor",)),
    "mixture": (("uniform", GEOMETRY, POISSON_GEOMETRY), ("gt", "sensor")),
}
#: The training setting whose sampler matches each test sampler (the diagonal of the mismatch matrix).
MATCHED = {"uniform": "uniform", GEOMETRY: "geometry", POISSON_GEOMETRY: "poisson-disk-geometry"}
TEST_SAMPLERS = ("uniform", GEOMETRY, POISSON_GEOMETRY)
BASELINES = ("linear", "colorization")
KS = (100, 200, 300, 500)


@dataclass(frozen=True)
class Budget:
    """Training and evaluation sizes of one run of the study."""

    steps: int
    scenes: int
    validation_scenes: int
    size: tuple[int, int]
    scales: tuple[int, ...]
    eval_frames: int
    eval_size: tuple[int, int]
    real_seeds: tuple[int, ...]
    bootstrap: int


FULL = Budget(
    steps=3000,
    scenes=1000,
    validation_scenes=32,
    size=(160, 120),
    scales=(1, 2),
    eval_frames=24,
    eval_size=(320, 240),
    real_seeds=(0, 1),
    bootstrap=10000,
)
QUICK = Budget(
    steps=30,
    scenes=16,
    validation_scenes=4,
    size=(64, 48),
    scales=(1,),
    eval_frames=3,
    eval_size=(96, 72),
    real_seeds=(0,),
    bootstrap=1000,
)


def training_configs(out: Path, budget: Budget, args) -> dict[str, TrainConfig]:
    return {
        name: TrainConfig(
            out=str(out / "train" / name),
            samplers=samplers,
            protocols=protocols,
            k=(100, 500),
            steps=budget.steps,
            batch=8,
            size=budget.size,
            scales=budget.scales,
            seed=0,
            scenes=budget.scenes,
            validation_scenes=budget.validation_scenes,
            validate_every=max(1, budget.steps // 10),
            checkpoint_every=max(1, budget.steps // 10),
            log_every=max(1, budget.steps // 100),
            learning_rate=4e-3,
            precision=args.precision,
            device=args.device,
            workers=args.workers,
            threads=args.threads,
            cache=str(args.cache or out / "cache"),
            progress=not args.no_progress,
        )
        for name, (samplers, protocols) in TRAINING.items()
    }


def model_spec(out: Path, name: str) -> str:
    return f"learned:checkpoint={out / 'train' / name / 'best.safetensors'}"


def evaluation_configs(out: Path, budget: Budget, progress: bool) -> dict[str, EvaluationConfig]:
    backends = [model_spec(out, name) for name in TRAINING] + ["learned", *BASELINES]
    common = dict(
        ks=KS,
        samplers=TEST_SAMPLERS,
        backends=backends,
        figures=0,
        bootstrap_resamples=budget.bootstrap,
        progress=progress,
    )
    width, height = budget.eval_size
    synthetic = dict(frames=budget.eval_frames, seed=0, width=width, height=height)
    configs = {
        f"synthetic-{protocol}": EvaluationConfig(
            dataset="synthetic", dataset_options={**synthetic, "protocol": protocol}, seeds=(0,), **common
        )
        for protocol in ("gt", "sensor")
    }
    for name, (folder, protocol) in REAL.items():
        if not folder.is_dir():
            print(f"(real frames {folder} absent: the study runs without {name})")
            continue
        configs[name] = EvaluationConfig(
            dataset="rgbd-folder",
            dataset_options={"path": str(folder), "protocol": protocol},
            exclude_sampled=True,
            seeds=budget.real_seeds,
            **common,
        )
    return configs


# ----------------------------------------------------------------------------- report
def fmt(value: float, digits: int = 3) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def pct(value: float) -> str:
    return "–" if not math.isfinite(value) else f"{value:+.1f}%"


def backend_label(spec: str, out: Path) -> str:
    for name in TRAINING:
        if spec == model_spec(out, name):
            return f"trained on {name}"
    return "shipped `learned`" if spec == "learned" else f"`{spec}`"


def training_table(configs: dict[str, TrainConfig]) -> list[str]:
    lines = [
        "| training setting | samplers | protocols | steps | training time | best validation MAE (step) |",
        "|---|---|---|---|---|---|",
    ]
    for name, config in configs.items():
        state = read_checkpoint(Path(config.out) / "last.safetensors").train_state
        best = state.get("best_val_mae")
        lines.append(
            f"| {name} | {', '.join(f'`{s}`' for s in config.samplers)} | {', '.join(config.protocols)} | "
            f"{state['step']} | {state['elapsed_s'] / 60:.1f} min | {fmt(best, 4)} "
            f"({state.get('best_step')}) |"
        )
    return lines


def mae_tables(summary, out: Path) -> list[str]:
    lines = []
    for sampler in TEST_SAMPLERS:
        lines += [
            f"Test sampler `{sampler}`: mean MAE [m] over frames, 95% bootstrap CI.",
            "",
            "| backend | " + " | ".join(f"K={k}" for k in KS) + " |",
            "|" + "---|" * (len(KS) + 1),
        ]
        for backend in summary_backends(summary):
            cells = []
            for k in KS:
                row = summary.row(backend, k, sampler)
                cells.append(f"{fmt(row['mean_mae'])} [{fmt(row['ci_low_mae'])}, {fmt(row['ci_high_mae'])}]")
            lines.append(f"| {backend_label(backend, out)} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def summary_backends(summary) -> list[str]:
    return list(dict.fromkeys(row["backend"] for row in summary.rows))


def test_sampler_table(summary, out: Path) -> list[str]:
    """Per backend: change of MAE of each test sampler against uniform, mean over K, (K with CI < 0)."""
    samplers = TEST_SAMPLERS[1:]
    lines = [
        "| backend | " + " | ".join(f"`{s}` vs `uniform`" for s in samplers) + " |",
        "|" + "---|" * (len(samplers) + 1),
    ]
    for backend in summary_backends(summary):
        cells = []
        for sampler in samplers:
            rel, wins, losses = [], 0, 0
            for k in KS:
                c = next(
                    c
                    for c in summary.comparisons
                    if (c["backend"], c["k"], c["sampler"], c["metric"]) == (backend, k, sampler, "mae")
                )
                rel.append(c["relative_change_pct"])
                wins, losses = wins + (c["ci_high"] < 0), losses + (c["ci_low"] > 0)
            cells.append(f"{pct(float(np.mean(rel)))} (better at {wins}, worse at {losses} of {len(KS)} K)")
        lines.append(f"| {backend_label(backend, out)} | " + " | ".join(cells) + " |")
    return lines


def mismatch_matrix(summary, out: Path) -> tuple[np.ndarray, list[str]]:
    """Mean MAE over K of each trained model (rows) under each test sampler (columns)."""
    matrix = np.array(
        [
            [
                np.mean([summary.row(model_spec(out, name), k, s)["mean_mae"] for k in KS])
                for s in TEST_SAMPLERS
            ]
            for name in TRAINING
        ]
    )
    return matrix, list(TRAINING)


def mismatch_table(summary, out: Path) -> list[str]:
    matrix, names = mismatch_matrix(summary, out)
    best = matrix.min(axis=0)
    lines = [
        "| trained on | "
        + " | ".join(f"test `{s}`" for s in TEST_SAMPLERS)
        + " | mean excess over the best |",
        "|" + "---|" * (len(TEST_SAMPLERS) + 2),
    ]
    for i, name in enumerate(names):
        cells = []
        for j, sampler in enumerate(TEST_SAMPLERS):
            mark = "*" if MATCHED.get(sampler) == name else ""
            cells.append(f"{fmt(matrix[i, j])}{mark} ({pct(100 * (matrix[i, j] / best[j] - 1))})")
        excess = float(np.mean(100 * (matrix[i] / best - 1)))
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {pct(excess)} |")
    return lines


def plot_mismatch(summaries: dict, out: Path, path: Path) -> None:
    fig = new_figure(4.2 * len(summaries), 3.8)
    for i, (name, summary) in enumerate(summaries.items()):
        matrix, rows = mismatch_matrix(summary, out)
        relative = 100 * (matrix / matrix.min(axis=0) - 1)
        ax = fig.add_subplot(1, len(summaries), i + 1)
        image = ax.imshow(relative, cmap="viridis")
        for (r, c), value in np.ndenumerate(relative):
            ax.text(c, r, f"{value:.0f}%", ha="center", va="center", color="white", fontsize=8)
        ax.set_xticks(range(len(TEST_SAMPLERS)), TEST_SAMPLERS, fontsize=7, rotation=25, ha="right")
        ax.set_yticks(range(len(rows)), rows, fontsize=8)
        ax.set_title(f"{name}: MAE above the best model (%)", fontsize=9)
        ax.set_xlabel("test sampler")
        ax.set_ylabel("training sampler")
        fig.colorbar(image, ax=ax, shrink=0.8, label="MAE above the best model (%)")
    save_figure(fig, path)


def against_interpolators(folder: Path, out: Path, bootstrap: int) -> list[str]:
    """Per learned backend: K at which its MAE is below both interpolators, per test sampler."""
    records = ResultsStore(folder / RESULTS_FILE).records()
    learned = [b for b in dict.fromkeys(r["backend"] for r in records) if b.startswith("learned")]
    lines = [
        "| backend | " + " | ".join(f"test `{s}`" for s in TEST_SAMPLERS) + " |",
        "|" + "---|" * (len(TEST_SAMPLERS) + 1),
    ]
    for backend in learned:
        rows = bar_rows(records, backend, BASELINES, resamples=bootstrap)
        cells = []
        for sampler in TEST_SAMPLERS:
            cell = [r for r in rows if r["sampler"] == sampler]
            below = sum(r["beats both"] for r in cell)
            significant = sum(r["significant"] for r in cell)
            gain = np.mean([100 * r["vs colorization"].mean_difference / r["colorization"][0] for r in cell])
            cells.append(f"{below}/{len(cell)} K ({significant} with CIs < 0); {pct(gain)} vs colorization")
        lines.append(f"| {backend_label(backend, out)} | " + " | ".join(cells) + " |")
    return lines


def report(train_configs: dict, summaries: dict, eval_configs: dict, out: Path, budget: Budget) -> str:
    lines = [
        "# Learned completion and the sampling pattern",
        "",
        f"Budget: {budget.steps} steps of batch 8 per model at {budget.size[0]}x{budget.size[1]} "
        f"(scales {list(budget.scales)}), {budget.scenes} training scenes; evaluation on "
        f"{budget.eval_frames} held-out synthetic scenes at {budget.eval_size[0]}x{budget.eval_size[1]} "
        "and the real frames. MAE in metres.",
        "",
        "## Training runs",
        "",
        *training_table(train_configs),
        "",
    ]
    for name, summary in summaries.items():
        cfg = eval_configs[name]
        options = dict(cfg.dataset_options)
        if "path" in options:
            options["path"] = os.path.relpath(options["path"], REPO)
        lines += [
            f"## {name}",
            "",
            f"dataset `{cfg.dataset}` {options}, seeds {list(cfg.seeds)}, "
            f"exclude_sampled={cfg.exclude_sampled}",
            "",
            "### 1. Test sampler against uniform, per backend",
            "",
            "Mean relative change of MAE over K (negative = better than uniform), and at how many K "
            "the paired 95% CI lies below / above 0.",
            "",
            *test_sampler_table(summary, out),
            "",
            "### 2. Train × test mismatch",
            "",
            "Mean MAE over K of each trained model under each test sampler, and (in brackets) how "
            "far above the best model for that test sampler; * marks the model trained with the "
            "test sampler.",
            "",
            *mismatch_table(summary, out),
            "",
            "### 3. Learned against linear and colorization",
            "",
            "At how many K the learned backend's mean MAE is below both interpolators (and with "
            "both paired CIs below 0), and its mean paired change against colorization.",
            "",
            *against_interpolators(out / "eval" / name, out, budget.bootstrap),
            "",
            "### MAE tables",
            "",
            *mae_tables(summary, out),
        ]
    lines += ["![mismatch](mismatch.png)", ""]
    text = "\n".join(lines)
    with atomic_write(out / "report.md") as tmp:
        tmp.write_text(text)
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="study-learned", type=Path)
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="tiny budget and frames (checks the pipeline)")
    size.add_argument("--budget", type=int, help=f"training steps per model (default {FULL.steps})")
    parser.add_argument(
        "--only",
        help=(
            "run only these evaluations (comma separated: synthetic-gt, synthetic-sensor, real, "
            "real-640x480, real-val)"
        ),
    )
    parser.add_argument(
        "--train-only",
        help="train only these settings (comma separated names of TRAINING) and stop: "
        "lets several processes train side by side",
    )
    parser.add_argument(
        "--eval-frames", type=int, help="held-out synthetic rooms to evaluate on (default 24)"
    )
    parser.add_argument("--cache", type=Path, help="folder of rendered training scenes (default OUT/cache)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument(
        "--precision",
        default="fp32",
        choices=("fp32", "bf16"),
        help="bf16 is faster only on CPUs with AVX512-BF16/AMX (and GPUs); 8x slower elsewhere",
    )
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args()
    budget = QUICK if args.quick else FULL
    if args.budget:
        budget = Budget(**{**budget.__dict__, "steps": args.budget})
    if args.eval_frames:
        budget = Budget(**{**budget.__dict__, "eval_frames": args.eval_frames})
    out = args.out
    train_configs = training_configs(out, budget, args)
    for name, config in train_configs.items():
        if args.train_only is None or name in args.train_only.split(","):
            print(f"== train {name}")
            train(config)
    if args.train_only is not None:
        return
    eval_configs = evaluation_configs(out, budget, not args.no_progress)
    if args.only:
        eval_configs = {k: v for k, v in eval_configs.items() if k in args.only.split(",")}
    summaries = {}
    for name, config in eval_configs.items():
        print(f"== evaluate {name}")
        summaries[name] = run_evaluation(config, out / "eval" / name)
    plot_mismatch(summaries, out, out / "mismatch.png")
    print(report(train_configs, summaries, eval_configs, out, budget))


if __name__ == "__main__":
    main()
