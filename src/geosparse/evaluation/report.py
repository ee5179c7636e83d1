"""The report of an evaluation, rebuilt from its records: summary.csv, summary.md and run.json.

Aggregation follows Marigold-DC: a metric is first averaged over the seeds of a frame, then
over frames; ``std`` is the standard deviation over frames (ddof 1). Paired comparisons of a
sampler against the reference (``uniform``) use the frames where both succeeded: mean
per-frame difference, its 95% CI from a hierarchical bootstrap (frames, then seeds within a
frame: :mod:`~geosparse.evaluation.statistics`), and the Wilcoxon signed-rank p of the
per-frame differences. Where a CI or the test cannot be formed (one frame and one seed; one
frame) the report prints "n/a" and the reason instead of a number.

Every numeric field of the successful records that is not a unit parameter, a count of
:data:`NOT_METRICS` or a time is such a metric, measures included. A metric that only some
records hold (the calibration fields of backends with predictive intervals; ``null`` where a
record's value is undefined) is averaged over the records that hold it, and is NaN ("–") for a
backend, K and sampler where none does; summary.md leaves a backend's column out when no row of
that backend has it. ``n_bounded`` (pixels a backend's output bound changed) is averaged like a
metric, not summed: the mean count per unit, comparable between runs of different sizes.
"""

from __future__ import annotations

import csv
import io
import json
import math
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import EvaluationConfig, config_dict
from .metrics import METRIC_NAMES
from .statistics import (
    hierarchical_bootstrap_ci,
    hierarchical_difference_ci,
    signed_rank_unavailable_reason,
    wilcoxon_p,
)
from .units import frame_units, unit_key

__all__ = [
    "Summary",
    "build_summary",
    "write_tables",
    "write_run_json",
    "per_frame_values",
    "per_frame_seed_values",
    "TABLE_FILES",
    "RUN_FILE",
    "format_p",
]

#: The report's tables, and the file that records the run.
TABLE_FILES = ("summary.csv", "summary.md")
RUN_FILE = "run.json"

#: Numeric record fields that are not metrics to average.
NOT_METRICS = {"k", "seed", "k_drawn", "n_eval_pixels", "input_n"}
COMPARED_METRICS = ("mae", "rmse")
#: The metrics measured in metres (the others: 1/km, ratios, shares).
METRES = ("mae", "rmse")


@dataclass
class Summary:
    """Aggregates of one evaluation.

    ``rows``: one dict per (backend, K, sampler) with n_frames, n_records, n_failed and
    ``mean_<metric>``, ``std_<metric>``, ``ci_low_<metric>``, ``ci_high_<metric>`` (CI only for MAE
    and RMSE; NaN with the reason in ``ci_note_<metric>`` where there is none).
    ``comparisons``: one dict per (backend, K, sampler ≠ reference, metric), with ``ci_note``
    and ``p_note`` saying why a CI or p-value is missing. ``failures``: the failed records.
    """

    rows: list[dict]
    comparisons: list[dict]
    failures: list[dict]
    metrics: list[str]
    out_dir: Path | None = None
    files: dict = field(default_factory=dict)

    @property
    def n_failed(self) -> int:
        return len(self.failures)

    @property
    def n_succeeded(self) -> int:
        return sum(r["n_records"] for r in self.rows)

    def row(self, backend: str, k: int, sampler: str) -> dict:
        return next(r for r in self.rows if (r["backend"], r["k"], r["sampler"]) == (backend, k, sampler))


def _latest(records: list[dict], config: EvaluationConfig, frame_ids: list[str]) -> list[dict]:
    """The last record of every unit of the config's grid (later records replace earlier ones)."""
    wanted = {unit for f in frame_ids for unit in frame_units(f, config)}
    latest: dict[tuple, dict] = {}
    for record in records:
        key = unit_key(record)
        if key in wanted and (record.get("status") == "ok" or latest.get(key, {}).get("status") != "ok"):
            latest[key] = record
    return [latest[key] for key in sorted(latest, key=str)]


def _metric_names(records: list[dict]) -> list[str]:
    names = {
        key
        for r in records
        if r.get("status") == "ok"
        for key, v in r.items()
        if isinstance(v, (int, float))
        and not isinstance(v, bool)
        and key not in NOT_METRICS
        and not key.startswith("time_")
    }
    return [m for m in METRIC_NAMES if m in names] + sorted(names - set(METRIC_NAMES))


def per_frame_seed_values(
    records: list[dict], backend: str, k: int, sampler: str, metric: str
) -> dict[str, list[float]]:
    """Frame id → the metric of each of that frame's seeds (successful records only)."""
    by_frame: dict[str, list[float]] = {}
    for r in records:
        if (r["backend"], r["k"], r["sampler"], r.get("status")) == (backend, k, sampler, "ok"):
            value = r.get(metric)
            if value is not None:
                by_frame.setdefault(r["frame"], []).append(float(value))
    return dict(sorted(by_frame.items()))


def per_frame_values(
    records: list[dict], backend: str, k: int, sampler: str, metric: str
) -> dict[str, float]:
    """Frame id → the metric averaged over that frame's seeds (successful records only)."""
    return {
        f: float(np.mean(v)) for f, v in per_frame_seed_values(records, backend, k, sampler, metric).items()
    }


def build_summary(records: list[dict], config: EvaluationConfig, frame_ids: list[str]) -> Summary:
    """Aggregate the records of the config's grid (see the module doc)."""
    latest = _latest(records, config, frame_ids)
    metrics = _metric_names(latest)
    rows, comparisons = [], []
    reference = config.reference_sampler
    for backend in config.backends:
        for k in config.ks:
            for sampler in config.samplers:
                rows.append(_row(latest, backend, k, sampler, metrics, config.bootstrap_resamples))
            for sampler in config.samplers:
                if sampler == reference:
                    continue
                for metric in COMPARED_METRICS:
                    comparisons.append(
                        _comparison(
                            latest, backend, k, sampler, reference, metric, config.bootstrap_resamples
                        )
                    )
    failures = [r for r in latest if r.get("status") != "ok"]
    return Summary(rows, comparisons, failures, metrics)


def _row(records, backend, k, sampler, metrics, n_resamples) -> dict:
    unit = [r for r in records if (r["backend"], r["k"], r["sampler"]) == (backend, k, sampler)]
    ok = [r for r in unit if r.get("status") == "ok"]
    row = {
        "backend": backend,
        "k": k,
        "sampler": sampler,
        "n_frames": len({r["frame"] for r in ok}),
        "n_records": len(ok),
        "n_failed": len(unit) - len(ok),
    }
    for metric in metrics:
        groups = list(per_frame_seed_values(records, backend, k, sampler, metric).values())
        values = np.array([np.mean(g) for g in groups])
        row[f"mean_{metric}"] = float(values.mean()) if values.size else math.nan
        row[f"std_{metric}"] = float(values.std(ddof=1)) if values.size > 1 else math.nan
        if metric in COMPARED_METRICS:
            ci = hierarchical_bootstrap_ci(groups, n_resamples=n_resamples)
            row[f"ci_low_{metric}"], row[f"ci_high_{metric}"], row[f"ci_note_{metric}"] = (
                ci.low,
                ci.high,
                ci.reason,
            )
    return row


def _comparison(records, backend, k, sampler, reference, metric, n_resamples) -> dict:
    a = per_frame_seed_values(records, backend, k, sampler, metric)
    b = per_frame_seed_values(records, backend, k, reference, metric)
    common = sorted(a.keys() & b.keys())
    av = np.array([np.mean(a[f]) for f in common])
    bv = np.array([np.mean(b[f]) for f in common])
    ci = hierarchical_difference_ci([a[f] for f in common], [b[f] for f in common], n_resamples=n_resamples)
    p_note = signed_rank_unavailable_reason(len(common))
    reference_mean = float(bv.mean()) if common else math.nan
    relative = (
        100.0 * (float(av.mean()) - reference_mean) / reference_mean
        if common and reference_mean
        else math.nan
    )
    return {
        "backend": backend,
        "k": k,
        "sampler": sampler,
        "reference": reference,
        "metric": metric,
        "n": len(common),
        "mean_difference": float((av - bv).mean()) if common else math.nan,
        "ci_low": ci.low,
        "ci_high": ci.high,
        "ci_note": ci.reason,
        "p_value": math.nan if p_note else wilcoxon_p(av, bv),
        "p_note": p_note,
        "relative_change_pct": relative,
    }


# ----------------------------------------------------------------------------- files
def _fmt(value, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{digits}f}"


def _unit(metric: str) -> str:
    """`` (m)`` after a metric in metres (the column's numbers are then metres too)."""
    return " (m)" if metric in METRES else ""


def _interval(low, high, reason: str, digits: int = 4) -> str:
    return f"n/a ({reason})" if reason else f"[{_fmt(low, digits)}, {_fmt(high, digits)}]"


def format_p(p: float) -> str:
    """A p-value as a report prints it: three decimals, ``< 0.001`` below that (never ``0.000``)."""
    if p is None or not math.isfinite(p):
        return "–"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _p_value(comparison: dict) -> str:
    note = comparison.get("p_note")
    return f"n/a ({note})" if note else format_p(comparison["p_value"])


def summary_csv(summary: Summary) -> str:
    """One row per backend × K × sampler: counts and mean/std of every metric, then the CI
    bounds of the compared metrics ("n/a" where there is none, the reason in ``ci_note_*``)."""
    columns = ["backend", "k", "sampler", "n_frames", "n_records", "n_failed"]
    for metric in summary.metrics:
        columns += [f"mean_{metric}", f"std_{metric}"]
    compared = [m for m in COMPARED_METRICS if m in summary.metrics]
    for metric in compared:
        columns += [f"ci_low_{metric}", f"ci_high_{metric}", f"ci_note_{metric}"]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in summary.rows:
        cells = {c: row[c] if isinstance(row.get(c), (str, int)) else _fmt(row.get(c), 6) for c in columns}
        for metric in compared:
            if row.get(f"ci_note_{metric}"):
                cells[f"ci_low_{metric}"] = cells[f"ci_high_{metric}"] = "n/a"
        writer.writerow([cells[c] for c in columns])
    return buffer.getvalue()


def summary_markdown(summary: Summary, config: EvaluationConfig, n_frames: int) -> str:
    """The paper's Table 1 layout per backend, the change against the reference, paired stats."""
    reference = config.reference_sampler
    lines = [
        "# Evaluation summary",
        "",
        f"Dataset `{config.dataset}` {json.dumps(config.dataset_options, sort_keys=True)}, "
        f"{n_frames} frames, "
        f"seeds {list(config.seeds)}, sampled from `{config.sample_from}`"
        f"{', sampled pixels excluded from the metrics' if config.exclude_sampled else ''}. "
        "Metrics are averaged over a frame's seeds, then over frames.",
        "",
    ]
    if not summary.n_succeeded:
        lines += [
            f"**Nothing succeeded**: all {summary.n_failed} units failed, so there are no numbers "
            "below and no figures; the errors are listed under Failures.",
            "",
        ]
    for backend in config.backends:
        lines += [f"## Backend `{backend}`", "", "MAE and RMSE in metres (mean over frames).", ""]
        header = "| K | " + " | ".join(f"{s} MAE (m) | {s} RMSE (m)" for s in config.samplers) + " |"
        lines += [header, "|" + "---|" * (1 + 2 * len(config.samplers))]
        for k in config.ks:
            cells = []
            for s in config.samplers:
                row = summary.row(backend, k, s)
                cells += [_fmt(row.get("mean_mae")), _fmt(row.get("mean_rmse"))]
            lines.append(f"| {k} | " + " | ".join(cells) + " |")
        others = [s for s in config.samplers if s != reference]
        if others:
            lines += [
                "",
                f"Against `{reference}`: relative change of the mean, paired per-frame difference "
                "(sampler − reference, metres) with its 95% CI (hierarchical bootstrap over frames, "
                "then seeds), Wilcoxon signed-rank p over frames.",
                "",
                "| K | sampler | metric | change | difference | 95% CI | p | frames |",
                "|---|---|---|---|---|---|---|---|",
            ]
            for c in summary.comparisons:
                if c["backend"] != backend:
                    continue
                change = c["relative_change_pct"]
                lines.append(
                    f"| {c['k']} | {c['sampler']} | {c['metric'].upper()}{_unit(c['metric'])} | "
                    f"{'–' if not math.isfinite(change) else f'{change:+.1f}%'} | "
                    f"{_fmt(c['mean_difference'])} | "
                    f"{_interval(c['ci_low'], c['ci_high'], c['ci_note'])} | "
                    f"{_p_value(c)} | {c['n']} |"
                )
        extra = _backend_extras(summary, backend)
        if extra:
            lines += [
                "",
                "Other metrics (mean over frames).",
                "",
                "| K | sampler | " + " | ".join(extra) + " |",
                "|" + "---|" * (2 + len(extra)),
            ]
            for row in (r for r in summary.rows if r["backend"] == backend):
                lines.append(
                    f"| {row['k']} | {row['sampler']} | "
                    + " | ".join(_fmt(row.get(f"mean_{m}")) for m in extra)
                    + " |"
                )
        lines.append("")
    if summary.failures:
        lines += [f"## Failures ({summary.n_failed} units)", ""]
        lines += [
            f"- frame `{r['frame']}` K={r['k']} `{r['sampler']}` seed {r['seed']} `{r['backend']}`: "
            f"{r.get('error')}"
            for r in summary.failures[:50]
        ]
        lines.append("")
    return "\n".join(lines)


def _backend_extras(summary: Summary, backend: str) -> list[str]:
    """The metrics beyond MAE and RMSE that some row of ``backend`` has a value of."""
    rows = [r for r in summary.rows if r["backend"] == backend]
    return [
        m
        for m in summary.metrics
        if m not in COMPARED_METRICS and any(math.isfinite(r.get(f"mean_{m}", math.nan)) for r in rows)
    ]


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    found = {"python": platform.python_version()}
    for name in ("geosparse", "numpy", "scipy", "numba", "h5py", "matplotlib", "torch"):
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            continue
    return found


#: The timed stages of a unit, in its record as ``time_<stage>_s``: the frame's normals (shared
#: by its units), the draw (shared by the backends completing it), the completion, the metrics.
TIMED_STAGES = ("normals", "sample", "complete", "measure")


def _timings(records: list[dict]) -> dict:
    """Backend → ``units`` (ok records) and ``mean_<stage>_s``, ``median_<stage>_s`` of every
    stage of :data:`TIMED_STAGES` over its ok records (NaN where no record has the stage)."""
    timings: dict[str, dict] = {}
    for r in records:
        if r.get("status") == "ok":
            t = timings.setdefault(r["backend"], {stage: [] for stage in TIMED_STAGES})
            for stage in t:
                value = r.get(f"time_{stage}_s")
                t[stage].append(math.nan if value is None else float(value))
    out = {}
    for backend, t in timings.items():
        out[backend] = {"units": len(t["complete"])}
        for stage, values in t.items():
            known = [v for v in values if math.isfinite(v)]
            out[backend][f"mean_{stage}_s"] = float(np.mean(known)) if known else math.nan
            out[backend][f"median_{stage}_s"] = float(np.median(known)) if known else math.nan
    return out


def write_tables(
    summary: Summary, config: EvaluationConfig, frame_ids: list[str], paths: dict[str, Path]
) -> None:
    """Write summary.csv and summary.md of the run's frames to ``paths`` (name → path, the names of
    :data:`TABLE_FILES`; the pipeline's staged files). When no unit succeeded they say so.
    """
    texts = {
        "summary.csv": summary_csv(summary),
        "summary.md": summary_markdown(summary, config, len(frame_ids)),
    }
    for name, text in texts.items():
        paths[name].write_text(text)


def write_run_json(
    path: Path,
    config: EvaluationConfig,
    summary: Summary,
    records: list[dict],
    frame_ids: list[str],
    *,
    started: float,
    n_run: int,
    executor: dict | None = None,
) -> None:
    """Write run.json to ``path``: command, parameters, frames, versions, commit, wall time,
    units, timings, executor.

    ``started`` is the run's start (``time.time()``), ``n_run`` the units evaluated by this run,
    ``executor`` where they ran (an executor session's ``describe()``: name, workers, resources).
    """
    latest = _latest(records, config, frame_ids)
    run = {
        "command": list(config.command) if config.command else sys.argv,
        "parameters": config_dict(config),
        "seeds": list(config.seeds),
        "frames": frame_ids,
        "versions": _versions(),
        "git_commit": _git_commit(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
        "wall_time_s": time.time() - started,
        "units": {
            "in_grid": len(frame_ids)
            * len(config.ks)
            * len(config.samplers)
            * len(config.seeds)
            * len(config.backends),
            "run_now": n_run,
            "failed": summary.n_failed,
        },
        "mean_seconds_per_unit": {
            backend: {key: value for key, value in t.items() if key.startswith("mean_")}
            for backend, t in _timings(latest).items()
        },
        "seconds_per_unit": _timings(latest),
        "executor": executor or {"name": "local", "workers": 1},
    }
    path.write_text(json.dumps(run, indent=2, default=str) + "\n")
