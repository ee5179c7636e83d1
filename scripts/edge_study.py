"""The edge study: does geometry-aware sampling reduce artifacts near edges and discontinuities,
and does uncertainty-driven (``active``) sampling beat coverage sampling at equal K?

Runs the evaluation harness (resumable: run the same command again to continue) for the samplers
of the sampler study plus ``active`` (``ACTIVE``), with the ``linear``, ``colorization`` and
``learned`` backends, K ∈ {100, 200, 300, 500}, on

- ``synthetic-gt``: held-out synthetic rooms (dataset seed 0; the shipped model trained on seed 1
  and was validated on seed 2), sampled from and evaluated on the true depth;
- ``synthetic-sensor``: the same rooms, sampled from the simulated Kinect's raw depth and
  evaluated on the true depth;
- ``real``: the real Kinect frames of ../shared/data/rgbd at 304×228 (the Marigold-DC protocol),
  sampled from and evaluated on the raw depth, the sampled pixels excluded,

and writes ``OUT/edges.md`` (every number with a paired 95 % bootstrap CI against ``uniform``,
and ``active`` against ``poisson-disk:weight=geometry``; the edge metrics of
:mod:`geosparse.evaluation.edges`; the sampling time per frame), ``OUT/edges.png`` and
``OUT/edges_active.png``.

    python scripts/edge_study.py [--out edge-study] [--quick] [--frames N] [--sensor-frames N] [--only NAMES]
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import numpy as np

from geosparse.evaluation import EvaluationConfig, run_evaluation
from geosparse.evaluation.config import canonical_spec
from geosparse.evaluation.report import per_frame_seed_values
from geosparse.evaluation.runner import RESULTS_FILE, ResultsStore
from geosparse.evaluation.statistics import hierarchical_difference_ci
from geosparse.io import atomic_write
from geosparse.viz import new_figure, save_figure

REPO = Path(__file__).resolve().parents[1]
RGBD = REPO.parent / "shared" / "data" / "rgbd"

# options explicit so that the records keep their meaning whatever the package defaults are
ACTIVE = canonical_spec("active:backend=learned,rounds=4,weight=geometry")
POISSON_GEOMETRY = "poisson-disk:weight=geometry"
SAMPLERS = (
    "uniform",
    "geometry:beta=2",
    "geometry:beta=1",
    "bernoulli",
    "stratified",
    "stratified:weight=geometry",
    "poisson-disk",
    POISSON_GEOMETRY,
    "mixture:lam=0.5",
    "stereo",
    ACTIVE,
)
#: The samplers that weight pixels by their geometric reliability (the abstract's "geometry-aware").
GEOMETRY_AWARE = (
    "geometry:beta=2",
    "geometry:beta=1",
    "stratified:weight=geometry",
    POISSON_GEOMETRY,
    "mixture:lam=0.5",
    ACTIVE,
)
BACKENDS = ("linear", "colorization", "learned")
KS = (100, 200, 300, 500)
#: The metrics compared: the iBims-1 depth-boundary errors (px), MAE in the band around the
#: truth's discontinuities and outside it (m), and the MAE over all pixels (m).
METRICS = ("eps_acc", "eps_comp", "mae_edge_band", "mae_off_band", "mae")
UNITS = {"eps_acc": "px", "eps_comp": "px", "mae_edge_band": "m", "mae_off_band": "m", "mae": "m"}
RESAMPLES = 5000
#: A sampler whose mean change exceeds this (%) is left off a panel of the figure (and named in
#: its title), so that the differences between the others stay readable.
OFF_SCALE_PCT = 100.0


#: The synthetic dataset holds this many rooms; ``--frames N`` (``--sensor-frames N``) evaluates
#: the first N of them under ``gt`` (``sensor``): the dataset stays the same, so a later run with a
#: larger N resumes and adds rooms.
ROOMS = 24


def studies(quick: bool, frames: dict[str, int]) -> dict[str, EvaluationConfig]:
    """The evaluations of the study, by name, in the order they run (the bar's first);
    ``frames``: protocol → synthetic rooms."""
    rooms, size = (3, (160, 120)) if quick else (ROOMS, (320, 240))
    frames = {protocol: 3 for protocol in frames} if quick else frames
    common = dict(
        ks=KS, samplers=SAMPLERS, backends=BACKENDS, figures=0, plots=False, bootstrap_resamples=1000
    )

    def synthetic(protocol: str) -> EvaluationConfig:
        options = dict(frames=rooms, seed=0, width=size[0], height=size[1], protocol=protocol)
        return EvaluationConfig(
            dataset="synthetic", dataset_options=options, seeds=(0,), limit=frames[protocol], **common
        )

    configs = {"synthetic-gt": synthetic("gt")}
    if RGBD.is_dir():
        configs["real"] = EvaluationConfig(
            dataset="rgbd-folder",
            dataset_options={"path": str(RGBD), "protocol": "marigold-dc-nyu"},
            exclude_sampled=True,
            seeds=(0,),
            **common,
        )
    else:
        print(f"(real frames {RGBD} absent: the study runs on synthetic data only)")
    configs["synthetic-sensor"] = synthetic("sensor")
    return configs


# ----------------------------------------------------------------------------- statistics
_MEMO: dict = {}


def paired(records, backend, k, sampler, reference, metric) -> dict:
    """(Memoised) :func:`paired_uncached`."""
    key = (id(records), backend, k, sampler, reference, metric)
    if key not in _MEMO:
        _MEMO[key] = paired_uncached(records, backend, k, sampler, reference, metric)
    return _MEMO[key]


def paired_uncached(records, backend, k, sampler, reference, metric) -> dict:
    """Mean of ``sampler``, of ``reference``, their paired difference and its 95 % CI, over the
    frames where both have the metric (seeds averaged within a frame)."""
    a = per_frame_seed_values(records, backend, k, sampler, metric)
    b = per_frame_seed_values(records, backend, k, reference, metric)
    common = sorted(a.keys() & b.keys())
    if not common:
        return {"n": 0, "a": math.nan, "b": math.nan, "diff": math.nan, "lo": math.nan, "hi": math.nan}
    av = np.array([np.mean(a[f]) for f in common])
    bv = np.array([np.mean(b[f]) for f in common])
    ci = hierarchical_difference_ci([a[f] for f in common], [b[f] for f in common], n_resamples=RESAMPLES)
    return {
        "n": len(common),
        "a": float(av.mean()),
        "b": float(bv.mean()),
        "diff": float((av - bv).mean()),
        "lo": ci.low,
        "hi": ci.high,
    }


def mean_time(records, k: int, sampler: str) -> float:
    """Mean sampling seconds per frame (one record per draw: the first backend's)."""
    times = [
        r["time_sample_s"]
        for r in records
        if r.get("status") == "ok" and r["k"] == k and r["sampler"] == sampler and r["backend"] == BACKENDS[0]
    ]
    return float(np.mean(times)) if times else math.nan


def recorded_seconds(records) -> float:
    """Seconds the records account for: each frame's normals once, each draw's sampling once,
    every completion (the rest of a run's time is the metrics, the report and loading)."""
    normals = {r["frame"]: r["time_normals_s"] for r in records}
    draws = {(r["frame"], r["k"], r["sampler"], r["seed"]): r["time_sample_s"] for r in records}
    return sum(normals.values()) + sum(draws.values()) + sum(r["time_complete_s"] for r in records)


def relative(c: dict) -> tuple[float, float, float]:
    """The paired difference and its CI in % of the reference's mean."""
    if not c["n"] or not c["b"]:
        return math.nan, math.nan, math.nan
    scale = 100.0 / c["b"]
    return c["diff"] * scale, c["lo"] * scale, c["hi"] * scale


# ----------------------------------------------------------------------------- report
def num(value: float, digits: int = 3) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def signed(value: float, digits: int = 3) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:+.{digits}f}"


def cell(c: dict, digits: int = 3) -> str:
    """``Δ [lo, hi]``, bold where the CI excludes 0."""
    text = f"{signed(c['diff'], digits)} [{signed(c['lo'], digits)}, {signed(c['hi'], digits)}]"
    return f"**{text}**" if c["n"] and (c["hi"] < 0 or c["lo"] > 0) else text


def verdict(cells: list[dict]) -> tuple[float, int, int]:
    """Mean relative change over K (%), and at how many K the CI is below / above 0."""
    rel = [relative(c)[0] for c in cells]
    return (
        float(np.nanmean(rel)) if np.isfinite(rel).any() else math.nan,
        sum(c["n"] > 0 and c["hi"] < 0 for c in cells),
        sum(c["n"] > 0 and c["lo"] > 0 for c in cells),
    )


def overview(records: dict, metric: str) -> list[str]:
    """One row per sampler: mean % change of ``metric`` against uniform over K, per setting ×
    backend, with (K below 0 / K above 0)."""
    settings = [(name, backend) for name in records for backend in BACKENDS]
    lines = [
        "| sampler | " + " | ".join(f"{n}, {b}" for n, b in settings) + " |",
        "|" + "---|" * (len(settings) + 1),
    ]
    for sampler in SAMPLERS[1:]:
        cells = []
        for name, backend in settings:
            comps = [paired(records[name], backend, k, sampler, "uniform", metric) for k in KS]
            mean, below, above = verdict(comps)
            cells.append(f"{signed(mean, 1)}% ({below}/{above})")
        mark = " (geometry-aware)" if sampler in GEOMETRY_AWARE else ""
        lines.append(f"| `{sampler}`{mark} | " + " | ".join(cells) + " |")
    return lines


def full_table(records, backend: str) -> list[str]:
    head = "| sampler | K | " + " | ".join(f"Δ{m} {UNITS[m]} [95% CI]" for m in METRICS) + " |"
    lines = [head, "|" + "---|" * (len(METRICS) + 2)]
    for k in KS:
        ref = {m: paired(records, backend, k, "uniform", "uniform", m)["a"] for m in METRICS}
        lines.append(f"| `uniform` (value) | {k} | " + " | ".join(num(ref[m]) for m in METRICS) + " |")
        for sampler in SAMPLERS[1:]:
            cells = [cell(paired(records, backend, k, sampler, "uniform", m)) for m in METRICS]
            lines.append(f"| `{sampler}` | {k} | " + " | ".join(cells) + " |")
    return lines


def active_table(records, backend: str) -> list[str]:
    lines = [
        "| K | MAE uniform | MAE PD-geometry | MAE active | active − PD-geometry [95% CI] | "
        "active − uniform [95% CI] | band MAE active − PD-geometry [95% CI] | "
        "sampling s/frame uniform / PD-geometry / active |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k in KS:
        vs_pd = paired(records, backend, k, ACTIVE, POISSON_GEOMETRY, "mae")
        vs_uni = paired(records, backend, k, ACTIVE, "uniform", "mae")
        band = paired(records, backend, k, ACTIVE, POISSON_GEOMETRY, "mae_edge_band")
        times = " / ".join(num(mean_time(records, k, s), 4) for s in ("uniform", POISSON_GEOMETRY, ACTIVE))
        lines.append(
            f"| {k} | {num(vs_uni['b'], 4)} | {num(vs_pd['b'], 4)} | {num(vs_pd['a'], 4)} | "
            f"{cell(vs_pd, 4)} ({signed(relative(vs_pd)[0], 1)}%) | {cell(vs_uni, 4)} "
            f"({signed(relative(vs_uni)[0], 1)}%) | {cell(band, 4)} | {times} |"
        )
    return lines


def bar_lines(records: dict) -> list[str]:
    if "synthetic-gt" not in records:
        return ["(synthetic-gt was not run)"]
    lines = []
    for k in (200, 500):
        c = paired(records["synthetic-gt"], "learned", k, ACTIVE, POISSON_GEOMETRY, "mae")
        met = "met" if c["a"] < c["b"] else "NOT met"
        lines.append(
            f"- K = {k}: `active` {num(c['a'], 4)} m against `{POISSON_GEOMETRY}` {num(c['b'], 4)} m, "
            f"difference {cell(c, 4)} m ({signed(relative(c)[0], 1)}%) over {c['n']} rooms: **{met}**."
        )
    return lines


def report(records: dict, configs: dict) -> str:
    lines = [
        "# Edge study",
        "",
        "Generated by `python scripts/edge_study.py` ([README.md](README.md#the-edge-study)). Paired "
        "per-frame differences (sampler − reference; negative = better for every metric here), mean "
        "over frames, with the 95 % hierarchical bootstrap CI of the paired difference "
        f"({RESAMPLES} resamples); **bold** where the CI excludes 0. Metrics "
        "([evaluate.md](../evaluate.md#depth-edge-errors)): `eps_acc` / `eps_comp` the iBims-1 "
        "depth-boundary accuracy / completeness (px, θ = 10 px), `mae_edge_band` the MAE within 3 px of the "
        "truth's discontinuities (|Δz|/z > 0.05), `mae_off_band` the MAE elsewhere, `mae` over all "
        f"evaluated pixels. `active` is `{ACTIVE}`.",
        "",
        "## Sizes",
        "",
    ]
    for name, cfg in configs.items():
        n_frames = len({r["frame"] for r in records[name]})
        options = {**cfg.dataset_options}
        if "path" in options:
            options["path"] = os.path.relpath(options["path"], REPO)
        lines.append(
            f"- `{name}`: dataset `{cfg.dataset}` {options}, {n_frames} frames, seeds {list(cfg.seeds)}, "
            f"exclude_sampled={cfg.exclude_sampled}; {len(records[name])} records; "
            f"{recorded_seconds(records[name]) / 60:.1f} min of recorded normals, sampling and "
            "completion time"
        )
    lines += [
        "",
        "## The bar: `active` with `learned` against `poisson-disk:weight=geometry`, synthetic-gt",
        "",
        *bar_lines(records),
        "",
        "## Overview: does geometry-aware sampling reduce edge artifacts?",
        "",
        "Mean change against `uniform` over the four K in % of uniform's value, and (in brackets) "
        "at how many K the CI lies entirely below 0 / entirely above 0.",
        "",
    ]
    for metric in ("mae_edge_band", "eps_acc", "eps_comp", "mae_off_band", "mae"):
        lines += [f"### `{metric}`", "", *overview(records, metric), ""]
    lines += ["## Active against coverage sampling at equal K", ""]
    for name in records:
        for backend in BACKENDS:
            lines += [f"### {name}, `{backend}`", "", *active_table(records[name], backend), ""]
    lines += ["## Every number: change against `uniform`", ""]
    for name in records:
        for backend in BACKENDS:
            lines += [f"### {name}, `{backend}`", "", *full_table(records[name], backend), ""]
    lines += ["![edge-band MAE](edges.png)", "", "![active against coverage](edges_active.png)", ""]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- figures
def plot_edges(records: dict, path: Path) -> None:
    """Edge-band MAE change against uniform (%, 95 % CI) per sampler over K: setting × backend."""
    names = list(records)
    fig = new_figure(4.6 * len(BACKENDS), 3.4 * len(names))
    for i, name in enumerate(names):
        for j, backend in enumerate(BACKENDS):
            ax = fig.add_subplot(len(names), len(BACKENDS), i * len(BACKENDS) + j + 1)
            off_scale = []
            for sampler in SAMPLERS[1:]:
                rel = np.array(
                    [
                        relative(paired(records[name], backend, k, sampler, "uniform", "mae_edge_band"))
                        for k in KS
                    ]
                )
                if rel[:, 0].mean() > OFF_SCALE_PCT:
                    off_scale.append(f"{sampler} {rel[:, 0].mean():+.0f}%")
                    continue
                style = "-" if sampler in GEOMETRY_AWARE else "--"
                ax.errorbar(
                    KS,
                    rel[:, 0],
                    yerr=[rel[:, 0] - rel[:, 1], rel[:, 2] - rel[:, 0]],
                    marker="o",
                    ls=style,
                    capsize=2,
                    label=sampler,
                )
            ax.axhline(0, color="black", lw=0.8)
            title = f"{name}, {backend}"
            if off_scale:
                title += "\n(off scale: " + ", ".join(off_scale) + ")"
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("K")
            ax.set_ylabel("edge-band MAE vs uniform [%]")
    fig.axes[0].legend(fontsize=6, loc="best")
    fig.tight_layout()
    save_figure(fig, path)


def plot_active(records: dict, path: Path) -> None:
    """MAE of uniform, Poisson-disk geometry and active over K: setting × backend."""
    names = list(records)
    fig = new_figure(4.2 * len(BACKENDS), 3.2 * len(names))
    for i, name in enumerate(names):
        for j, backend in enumerate(BACKENDS):
            ax = fig.add_subplot(len(names), len(BACKENDS), i * len(BACKENDS) + j + 1)
            for sampler in ("uniform", POISSON_GEOMETRY, ACTIVE):
                means = [paired(records[name], backend, k, sampler, sampler, "mae")["a"] for k in KS]
                ax.plot(
                    KS, means, marker="o", label="active (learned, R = 4)" if sampler == ACTIVE else sampler
                )
            ax.set_title(f"{name}, {backend}", fontsize=9)
            ax.set_xlabel("K")
            ax.set_ylabel("MAE [m]")
    fig.axes[0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    save_figure(fig, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="edge-study")
    parser.add_argument("--quick", action="store_true", help="fewer, smaller frames (a smoke run)")
    parser.add_argument(
        "--frames", type=int, default=12, help=f"synthetic rooms under gt, at most {ROOMS} (default 12)"
    )
    parser.add_argument(
        "--sensor-frames",
        type=int,
        default=6,
        help=f"synthetic rooms under sensor, at most {ROOMS} (default 6: the 2-core machine's 35 minutes)",
    )
    parser.add_argument("--only", help="run only these evaluations (comma separated)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args()
    out = Path(args.out)
    configs = studies(args.quick, {"gt": args.frames, "sensor": args.sensor_frames})
    if args.only:
        configs = {k: v for k, v in configs.items() if k in args.only.split(",")}
    records = {}
    for name, config in configs.items():
        print(f"== {name}", flush=True)
        config.progress = not args.no_progress
        run_evaluation(config, out / name)
        records[name] = [
            r for r in ResultsStore(out / name / RESULTS_FILE).records() if r.get("status") == "ok"
        ]
    plot_edges(records, out / "edges.png")
    plot_active(records, out / "edges_active.png")
    text = report(records, configs)
    with atomic_write(out / "edges.md") as tmp:
        tmp.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
