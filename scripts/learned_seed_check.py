"""How much of the train × test study's differences between training samplers is the training
seed? Compares every model of the study against the ``uniform`` model (seed 0), and a second
``uniform`` model trained with seed 1, on the same frames, sampling seeds and K.

For each evaluation and test sampler: per frame, the MAE averaged over the K of the study and
the sampling seeds; then the paired mean relative change against the seed-0 ``uniform`` model,
with a 95 % bootstrap CI over frames. A training sampler whose change lies well outside the
seed-1 model's is a difference the seed does not explain.

    python scripts/learned_seed_check.py STUDY_OUT SEED_EVAL_PREFIX SEED_MODEL_SPEC

with STUDY_OUT the folder of ``scripts/learned_study.py`` and SEED_EVAL_PREFIX the prefix of
the seed model's evaluation folders (``PREFIX-gt``, ``PREFIX-sensor``, ``PREFIX-real``), made by
``geosparse evaluate`` with the study's settings (docs/study/learned.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from learned_study import KS, TEST_SAMPLERS, TRAINING, model_spec

from geosparse.evaluation.report import per_frame_values
from geosparse.evaluation.runner import RESULTS_FILE, ResultsStore
from geosparse.evaluation.statistics import paired_bootstrap_ci

EVALUATIONS = {"synthetic-gt": "gt", "synthetic-sensor": "sensor", "real": "real"}


def mean_over_k(records: list[dict], backend: str, sampler: str) -> dict[str, float]:
    """Frame id → MAE averaged over the study's K (each averaged over the sampling seeds)."""
    per_k = [per_frame_values(records, backend, k, sampler, "mae") for k in KS]
    frames = sorted(set.intersection(*(set(v) for v in per_k)))
    return {f: float(np.mean([v[f] for v in per_k])) for f in frames}


def relative_change(model: dict[str, float], reference: dict[str, float]) -> tuple[float, float, float]:
    """Paired mean of (model − reference) / reference mean, in %, with its bootstrap CI."""
    frames = sorted(set(model) & set(reference))
    a = np.array([model[f] for f in frames])
    b = np.array([reference[f] for f in frames])
    mean, low, high = paired_bootstrap_ci(a, b)
    scale = 100 / b.mean()
    return mean * scale, low * scale, high * scale


def table(study: Path, seed_prefix: str, seed_spec: str) -> list[str]:
    header = (
        "| evaluation | test sampler | seed-1 `uniform` | "
        + " | ".join(f"trained on {name}" for name in TRAINING if name != "uniform")
        + " |"
    )
    lines = [header, "|" + "---|" * (len(TRAINING) + 2)]
    reference_spec = model_spec(study, "uniform")
    for name, suffix in EVALUATIONS.items():
        folder, seed_folder = study / "eval" / name, Path(f"{seed_prefix}-{suffix}")
        if not (folder / RESULTS_FILE).is_file() or not (seed_folder / RESULTS_FILE).is_file():
            continue
        records = ResultsStore(folder / RESULTS_FILE).records()
        seed_records = ResultsStore(seed_folder / RESULTS_FILE).records()
        for sampler in TEST_SAMPLERS:
            reference = mean_over_k(records, reference_spec, sampler)
            cells = [relative_change(mean_over_k(seed_records, seed_spec, sampler), reference)]
            cells += [
                relative_change(mean_over_k(records, model_spec(study, other), sampler), reference)
                for other in TRAINING
                if other != "uniform"
            ]
            lines.append(
                f"| {name} | `{sampler}` | "
                + " | ".join(f"{m:+.1f}% [{lo:+.1f}, {hi:+.1f}]" for m, lo, hi in cells)
                + " |"
            )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", type=Path)
    parser.add_argument("seed_prefix")
    parser.add_argument("seed_spec")
    args = parser.parse_args()
    print("\n".join(table(args.study, args.seed_prefix, args.seed_spec)))


if __name__ == "__main__":
    main()
