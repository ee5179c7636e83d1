"""What a training run shows and writes about itself: the progress bar, train.csv, curves.png
and run.json (every file written atomically)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import platform
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from ..io import atomic_write
from .model import parameter_count
from .train_config import TrainConfig

__all__ = [
    "CSV_FIELDS",
    "Progress",
    "write_csv",
    "write_curves",
    "curves_figure",
    "write_json",
    "run_info",
    "median_rate",
]

CSV_FIELDS = ("step", "epoch", "loss", "val_mae", "val_rmse", "lr", "samples_per_s", "elapsed_s")
_BUDGET_BAR = "{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining} of the time budget{postfix}"
#: Steps in the running mean of the loss on the progress bar.
RUNNING_STEPS = 25


class Progress:
    """The training bar: steps (of ``steps``) or seconds (of the ``minutes`` budget), the running
    mean of the loss over the last :data:`RUNNING_STEPS` steps, samples/s and the time left."""

    def __init__(self, config: TrainConfig, step: int, budget_spent_s: float):
        self.by_time = config.minutes is not None
        self.losses: deque[float] = deque(maxlen=RUNNING_STEPS)
        self.val_mae: float | None = None
        if self.by_time:
            total = 60.0 * config.minutes
            self.bar = tqdm(
                total=round(total),
                initial=min(round(budget_spent_s), round(total)),
                desc="train",
                unit="s",
                bar_format=_BUDGET_BAR,
                disable=not config.progress,
                dynamic_ncols=True,
            )
        else:
            self.bar = tqdm(
                total=config.steps,
                initial=step,
                desc="train",
                unit="step",
                disable=not config.progress,
                dynamic_ncols=True,
            )

    def update(self, step: int, loss: float, samples_per_s: float | None, budget_spent_s: float) -> None:
        """After a step: its loss, the recent throughput, the run's seconds of budget spent."""
        self.losses.append(loss)
        parts = [f"step {step}"] if self.by_time else []
        parts.append(f"loss {np.mean(self.losses):.4f}")
        if samples_per_s:
            parts.append(f"{samples_per_s:.1f} samples/s")
        if self.val_mae is not None:
            parts.append(f"val MAE {self.val_mae:.3f} m")
        self.bar.set_postfix_str(", ".join(parts), refresh=False)
        if self.by_time:
            self.bar.update(max(0, min(round(budget_spent_s), self.bar.total) - self.bar.n))
        else:
            self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def write_json(path: Path, data: dict) -> None:
    with atomic_write(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")


def write_csv(path: Path, history: list[dict]) -> None:
    """train.csv: one row per logged step (:data:`CSV_FIELDS`; empty where not measured)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_FIELDS, extrasaction="ignore")
    writer.writeheader()
    for row in history:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in CSV_FIELDS})
    with atomic_write(path) as tmp:
        tmp.write_text(buffer.getvalue())


def write_curves(path: Path, history: list[dict]) -> None:
    """curves.png: :func:`curves_figure` of the run's rows."""
    from ..viz import save_figure

    save_figure(curves_figure(history), path)


def curves_figure(history: list[dict]):
    """The training loss and the validation MAE and RMSE (metres) against the step."""
    from ..viz import new_figure

    fig = new_figure(10, 3.6)
    loss_ax, val_ax = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    rows = [r for r in history if "samples_per_s" in r]
    if rows:
        losses = [r["loss"] for r in rows]
        loss_ax.plot(
            [r["step"] for r in rows], losses, color="tab:blue", marker="." if len(rows) < 60 else None
        )
        if min(losses) > 0:  # the uncertainty's NLL term makes the loss negative once it is sure
            loss_ax.set_yscale("log")
    loss_ax.set(
        xlabel="step", ylabel="training loss (L1 / sparse median + w·NLL, unitless)", title="training loss"
    )
    rows = [r for r in history if r.get("val_mae") is not None]
    if rows:
        steps = [r["step"] for r in rows]
        val_ax.plot(steps, [r["val_mae"] for r in rows], marker="o", label="MAE")
        val_ax.plot(steps, [r["val_rmse"] for r in rows], marker="s", label="RMSE")
        val_ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2, frameon=False, fontsize=8)
    val_ax.set(xlabel="step", ylabel="validation error (m)", title="validation error")
    return fig


def run_info(config: TrainConfig, description: dict, model, started: float, threads: str) -> dict:
    """run.json's description of the run: command, settings, data, versions and machine."""
    return {
        "command": list(config.command) if config.command else sys.argv,
        "settings": config.settings(),
        "seed": config.seed,
        "data": description,
        "parameters": parameter_count(model),
        "versions": _versions(),
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "threads": threads,
            "device": config.device,
        },
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
    }


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    found = {"python": platform.python_version()}
    for name in ("geosparse", "torch", "numpy", "safetensors"):
        with contextlib.suppress(PackageNotFoundError):
            found[name] = version(name)
    return found


def median_rate(history: list[dict]) -> float | None:
    """The median samples/s of the logged rows."""
    rates = [row["samples_per_s"] for row in history if row.get("samples_per_s")]
    return float(np.median(rates)) if rates else None
