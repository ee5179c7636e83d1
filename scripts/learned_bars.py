"""Does ``learned`` beat ``linear`` and ``colorization``? Tables from evaluation folders.

Reads the ``results.jsonl`` of one or more ``geosparse evaluate`` folders that ran the
backends ``learned`` (any spec starting with it), ``linear`` and ``colorization`` on the same
units, and prints, per folder, sampler and K: every backend's mean MAE over frames with its 95%
bootstrap CI (the harness's aggregation: seeds of a frame averaged first), the paired
per-frame difference learned − baseline with its 95% bootstrap CI and Wilcoxon p, and whether
learned has the lower MAE than both baselines.

    python scripts/learned_bars.py runs/bars-gt runs/bars-sensor [--learned learned]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from geosparse.evaluation.report import per_frame_values
from geosparse.evaluation.runner import RESULTS_FILE, ResultsStore
from geosparse.evaluation.statistics import bootstrap_mean_ci, compare_paired

BASELINES = ("linear", "colorization")


def load(folder: Path) -> tuple[list[dict], dict]:
    records = ResultsStore(folder / RESULTS_FILE).records()
    settings = json.loads((folder / "config.json").read_text())
    return records, settings


def bar_rows(records: list[dict], learned: str, baselines=BASELINES, resamples: int = 10000) -> list[dict]:
    """One dict per (sampler, K) with each backend's MAE and CI and the paired differences."""
    ok = [r for r in records if r.get("status") == "ok"]
    rows = []
    for sampler in sorted({r["sampler"] for r in ok}):
        for k in sorted({int(r["k"]) for r in ok if r["sampler"] == sampler}):
            values = {b: per_frame_values(ok, b, k, sampler, "mae") for b in (learned, *baselines)}
            row = {"sampler": sampler, "k": k}
            for backend, per_frame in values.items():
                v = np.array(list(per_frame.values()))
                row[backend] = (
                    float(v.mean()) if v.size else float("nan"),
                    *bootstrap_mean_ci(v, n_resamples=resamples),
                    int(v.size),
                )
            for baseline in baselines:
                common = sorted(values[learned].keys() & values[baseline].keys())
                c = compare_paired(
                    [values[learned][f] for f in common],
                    [values[baseline][f] for f in common],
                    n_resamples=resamples,
                )
                row[f"vs {baseline}"] = c
            row["beats both"] = all(row[f"vs {b}"].mean_difference < 0 for b in baselines)
            row["significant"] = all(row[f"vs {b}"].ci_high < 0 for b in baselines)
            rows.append(row)
    return rows


def markdown(rows: list[dict], learned: str, title: str, baselines=BASELINES) -> str:
    head = (
        f"| sampler | K | {learned} MAE [95% CI] | "
        + " | ".join(f"{b} MAE [95% CI]" for b in baselines)
        + " | "
        + " | ".join(f"{learned} − {b} [95% CI], p" for b in baselines)
        + " | lower than both |"
    )
    lines = [f"**{title}**", "", head, "|" + "---|" * (4 + 2 * len(baselines))]
    for row in rows:
        cells = [f"`{row['sampler']}`", str(row["k"])]
        for backend in (learned, *baselines):
            mean, low, high, _ = row[backend]
            cells.append(f"{mean:.4f} [{low:.4f}, {high:.4f}]")
        for baseline in baselines:
            c = row[f"vs {baseline}"]
            cells.append(f"{c.mean_difference:+.4f} [{c.ci_low:+.4f}, {c.ci_high:+.4f}], {c.p_value:.2g}")
        cells.append(("yes" if row["beats both"] else "**no**") + (" (CI < 0)" if row["significant"] else ""))
        lines.append("| " + " | ".join(cells) + " |")
    n_frames = min(row[learned][3] for row in rows) if rows else 0
    lines += ["", f"{n_frames} frames per cell; MAE in metres."]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, help="evaluation output folders")
    parser.add_argument("--learned", default="learned", help="the learned backend spec in the records")
    args = parser.parse_args()
    all_rows = []
    for folder in args.folders:
        records, settings = load(folder)
        rows = bar_rows(records, args.learned)
        all_rows += rows
        options = settings.get("dataset_options", {})
        print(markdown(rows, args.learned, f"{folder.name}: {settings.get('dataset')} {options}"))
    met = sum(r["beats both"] for r in all_rows)
    print(f"learned has the lower MAE than both baselines in {met} of {len(all_rows)} (sampler, K) cells")


if __name__ == "__main__":
    main()
