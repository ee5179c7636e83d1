"""The hierarchical bootstrap against exact enumeration, and "n/a" where nothing can be said."""

from __future__ import annotations

import csv
import io
import itertools
from fractions import Fraction

import numpy as np
import pytest

from geosparse.evaluation import EvaluationConfig
from geosparse.evaluation.report import build_summary, summary_csv, summary_markdown
from geosparse.evaluation.statistics import (
    hierarchical_bootstrap_ci,
    hierarchical_bootstrap_means,
    hierarchical_difference_ci,
)


def exact_distribution(groups) -> dict[float, Fraction]:
    """Every outcome of one hierarchical resample, enumerated, with its exact probability."""
    n = len(groups)
    outcomes: dict[float, Fraction] = {}
    for frames in itertools.product(range(n), repeat=n):
        seed_choices = [itertools.product(groups[f], repeat=len(groups[f])) for f in frames]
        weight = Fraction(1, n**n)
        for f in frames:
            weight /= len(groups[f]) ** len(groups[f])
        for seeds in itertools.product(*seed_choices):
            value = round(float(np.mean([np.mean(s) for s in seeds])), 12)
            outcomes[value] = outcomes.get(value, Fraction(0)) + weight
    return outcomes


@pytest.mark.parametrize("groups", [[[1.0, 3.0], [2.0, 7.0]], [[0.5, 1.0, 4.0], [2.0]]])
def test_resample_distribution_matches_exact_enumeration(groups):
    exact = exact_distribution(groups)
    values = np.array(list(exact))
    probs = np.array([float(p) for p in exact.values()])
    mean = float(values @ probs)
    var = float(((values - mean) ** 2) @ probs)
    n = 200_000
    (draws,) = hierarchical_bootstrap_means(groups, n_resamples=n, seed=3)
    assert abs(draws.mean() - mean) < 4 * np.sqrt(var / n)
    assert draws.var() == pytest.approx(var, rel=0.02)
    for point in np.quantile(values, [0.1, 0.3, 0.5, 0.7, 0.9]):
        exact_cdf = float(probs[values <= point + 1e-12].sum())
        assert np.mean(draws <= point + 1e-12) == pytest.approx(exact_cdf, abs=0.005)


def test_one_frame_many_seeds_gives_the_seed_spread():
    seeds = np.array([0.21, 0.25, 0.19, 0.30, 0.22, 0.27, 0.24, 0.18])
    ci = hierarchical_bootstrap_ci([seeds], n_resamples=100_000)
    assert ci.reason == "" and ci.low < seeds.mean() < ci.high
    # one frame: the bootstrap of the mean of 8 values, sd = population sd / sqrt(8)
    (draws,) = hierarchical_bootstrap_means([seeds], n_resamples=100_000)
    assert draws.std() == pytest.approx(seeds.std() / np.sqrt(8), rel=0.02)
    assert ci.high - ci.low == pytest.approx(2 * 1.96 * seeds.std() / np.sqrt(8), rel=0.08)


def test_one_frame_one_seed_has_no_interval():
    ci = hierarchical_bootstrap_ci([[0.2]])
    assert np.isnan(ci.low) and np.isnan(ci.high) and ci.reason == "one frame, one seed: nothing to resample"
    assert hierarchical_bootstrap_ci([]).reason == "no successful frame"
    assert hierarchical_difference_ci([[0.2]], [[0.3]]).reason.startswith("one frame, one seed")


def test_one_seed_per_frame_is_the_frame_bootstrap():
    frames = np.random.default_rng(0).uniform(0.1, 0.4, size=12)
    (draws,) = hierarchical_bootstrap_means([[v] for v in frames], n_resamples=100_000)
    assert draws.std() == pytest.approx(frames.std() / np.sqrt(12), rel=0.02)


def test_difference_pairs_frames_and_draws_seeds_independently():
    rng = np.random.default_rng(1)
    base = rng.uniform(0.1, 1.0, size=10)  # frames differ far more than the samplers
    ci = hierarchical_difference_ci([[b + 0.05] for b in base], [[b] for b in base])
    assert ci.low == pytest.approx(0.05) and ci.high == pytest.approx(0.05), "the frame draws are shared"
    a_seeds = np.array([0.3, 0.5, 0.2, 0.6, 0.4, 0.45, 0.35, 0.55])
    ci = hierarchical_difference_ci([a_seeds], [[0.1]], n_resamples=100_000)
    width = 2 * 1.96 * a_seeds.std() / np.sqrt(8)
    assert ci.high - ci.low == pytest.approx(width, rel=0.08), "one frame: A's seed spread alone"


def test_large_runs_are_resampled_in_chunks():
    frame_values = np.arange(1500, dtype=float)  # every seed of frame f is f: a resample is a frame mean
    groups = [np.full(3, v) for v in frame_values]
    (draws,) = hierarchical_bootstrap_means(groups, n_resamples=800)  # 3.6 M draws: two chunks
    sd = frame_values.std() / np.sqrt(frame_values.size)
    assert abs(draws.mean() - frame_values.mean()) < 4 * sd / np.sqrt(800)
    assert draws.std() == pytest.approx(sd, rel=0.1)


def _records(n_frames: int, n_seeds: int) -> list[dict]:
    rng = np.random.default_rng(7)
    records = []
    for f in range(n_frames):
        for seed in range(n_seeds):
            for sampler, offset in (("uniform", 0.0), ("geometry", -0.05)):
                mae = 0.3 + 0.05 * f + offset + rng.normal(0, 0.02)
                records.append(
                    {
                        "frame": f"f{f}",
                        "k": 100,
                        "sampler": sampler,
                        "seed": seed,
                        "backend": "linear",
                        "status": "ok",
                        "mae": mae,
                        "rmse": 1.5 * mae,
                    }
                )
    return records


def _report(n_frames: int, n_seeds: int):
    config = EvaluationConfig(
        dataset="synthetic",
        ks=(100,),
        samplers=("uniform", "geometry"),
        backends=("linear",),
        seeds=tuple(range(n_seeds)),
        bootstrap_resamples=2000,
    )
    summary = build_summary(_records(n_frames, n_seeds), config, [f"f{f}" for f in range(n_frames)])
    rows = list(csv.DictReader(io.StringIO(summary_csv(summary))))
    return summary, summary_markdown(summary, config, n_frames), rows


def test_report_of_one_frame_and_one_seed_says_na_and_why():
    summary, md, rows = _report(1, 1)
    assert (
        "| n/a (one frame, one seed: nothing to resample) | n/a (one frame: a test needs several) | 1 |" in md
    )
    assert rows[0]["ci_low_mae"] == rows[0]["ci_high_mae"] == "n/a"
    assert rows[0]["ci_note_mae"] == "one frame, one seed: nothing to resample"
    assert all(np.isnan(c["p_value"]) for c in summary.comparisons)


def test_report_of_one_frame_and_eight_seeds_has_a_real_interval():
    summary, md, rows = _report(1, 8)
    c = next(c for c in summary.comparisons if c["metric"] == "mae")
    assert c["ci_note"] == "" and c["ci_low"] < c["mean_difference"] < c["ci_high"]
    assert c["ci_high"] - c["ci_low"] > 0.01, "seed variation (sd 0.02 per draw) widens the CI"
    assert c["p_note"] == "one frame: a test needs several" and "p = 1.000" not in md
    assert rows[0]["ci_note_mae"] == "" and float(rows[0]["ci_low_mae"]) < float(rows[0]["ci_high_mae"])


def test_report_of_several_frames_tests_and_bounds():
    summary, md, _ = _report(6, 2)
    c = next(c for c in summary.comparisons if c["metric"] == "mae")
    assert c["ci_note"] == c["p_note"] == "" and c["ci_high"] < 0 and 0 < c["p_value"] < 0.05
    assert "n/a" not in md
