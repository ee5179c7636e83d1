"""Figures of an evaluation, as PNG: error against K, and the paper's qualitative panels.

- ``error_vs_k_<backend>.png``: MAE and RMSE against K, one line per sampler, with the
  bootstrap 95% CI of the mean over frames as error bars.
- ``qualitative_<frame>_<backend>_k<K>.png`` (first ``config.figures`` frames, first seed,
  every K): RGB, reliability map and GT in the first row; then per sampler its points, the
  completion and the absolute-error heat-map with the frame's RMSE in the title. The samples
  and completions are recomputed from the unit parameters (they are reproducible), which costs
  one completion per sampler and K.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from ..completion import complete_with_uncertainty, get_backend
from ..geometry import angle_score
from ..options import parse_spec
from ..viz import (
    new_figure,
    robust_range,
    save_figure,
    show_depth,
    show_error,
    show_reliability,
    show_samples,
)
from .metrics import depth_metrics, evaluation_mask
from .units import draw_unit_sample, prepare_frame

__all__ = ["plot_error_vs_k", "error_vs_k_figure", "qualitative_panel", "qualitative_figure", "write_figures"]

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", name)


def plot_error_vs_k(summary, backend: str, samplers, ks, path) -> Path:
    """Write :func:`error_vs_k_figure` as a PNG; returns the path."""
    return save_figure(error_vs_k_figure(summary, backend, samplers, ks), path)


def error_vs_k_figure(summary, backend: str, samplers, ks):
    """MAE and RMSE against K for one backend, one line per sampler, CI bars."""
    fig = new_figure(10.0, 4.0)
    for index, metric in enumerate(("mae", "rmse")):
        ax = fig.add_subplot(1, 2, index + 1)
        for n, sampler in enumerate(samplers):
            rows = [summary.row(backend, k, sampler) for k in ks]
            # .get: a metric no record of this backend has, or a CI that is n/a, is NaN: no point
            mean = np.array([r.get(f"mean_{metric}", np.nan) for r in rows])
            low = np.array([r.get(f"ci_low_{metric}", np.nan) for r in rows])
            high = np.array([r.get(f"ci_high_{metric}", np.nan) for r in rows])
            ax.errorbar(
                np.array(ks) + (n - (len(samplers) - 1) / 2) * 3,
                mean,
                yerr=[mean - low, high - mean],
                marker="o",
                capsize=3,
                color=COLOURS[n % len(COLOURS)],
                label=sampler,
            )
        ax.set_xlabel("K (sparse points)")
        ax.set_ylabel(f"{metric.upper()} (m)")
        ax.set_title(f"{metric.upper()} vs K ({backend})", fontsize=10)
        ax.grid(alpha=0.3)
    # one legend for both panels, under them: never over the data
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(
        handles, labels, loc="outside lower center", ncol=min(len(labels), 4), fontsize=8, frameon=False
    )
    return fig


def qualitative_panel(frame, k: int, samplers, backend_spec: str, seed: int, config, normals, path) -> Path:
    """Write :func:`qualitative_figure` as a PNG; returns the path."""
    return save_figure(qualitative_figure(frame, k, samplers, backend_spec, seed, config, normals), path)


def qualitative_figure(frame, k: int, samplers, backend_spec: str, seed: int, config, normals):
    """The paper's qualitative figure for one frame and K (see the module doc)."""
    backend = get_backend(backend_spec)
    draws = [draw_unit_sample(frame, normals, k, s, seed, config.sample_from) for s in samplers]
    reliability = next((d.weights for d in draws if d.weights is not None), None)
    if reliability is None and normals is not None:
        reliability = angle_score(normals)
    valid = evaluation_mask(frame.gt, frame.eval_mask)
    h, w = frame.depth.shape
    cell = 3.6
    fig = new_figure(3 * cell, (1 + len(samplers)) * cell * h / w + 0.5 * (1 + len(samplers)))
    grid = fig.add_gridspec(1 + len(samplers), 3)
    ax = fig.add_subplot(grid[0, 0])
    ax.imshow(frame.rgb)
    ax.set_title(f"RGB {frame.id}")
    ax.set_axis_off()
    if reliability is not None:
        show_reliability(fig.add_subplot(grid[0, 1]), reliability)
    errors = []
    for sampler, drawn in zip(samplers, draws, strict=True):
        prediction = complete_with_uncertainty(backend, frame.rgb, drawn.depth, frame.intrinsics).depth
        error = np.where(valid, np.abs(prediction - frame.gt), np.nan)
        errors.append((sampler, drawn, prediction, error, depth_metrics(prediction, frame.gt, valid)["rmse"]))
    # one colour range for the truth and every completion of the frame (robust percentiles)
    vmin, vmax = robust_range(np.where(valid, frame.gt, 0), *(e[2] for e in errors))
    show_depth(fig.add_subplot(grid[0, 2]), np.where(valid, frame.gt, 0), "GT depth", vmin, vmax)
    error_max = (
        float(np.nanpercentile(np.concatenate([e[3].ravel() for e in errors]), 98)) if errors else None
    )
    for row, (sampler, drawn, prediction, error, rmse) in enumerate(errors, start=1):
        show_samples(
            fig.add_subplot(grid[row, 0]), frame.rgb, drawn.rows, drawn.cols, f"{sampler}: K={drawn.k}"
        )
        show_depth(
            fig.add_subplot(grid[row, 1]),
            prediction,
            f"{parse_spec(backend_spec)[0]} completion",
            vmin,
            vmax,
        )
        show_error(fig.add_subplot(grid[row, 2]), error, f"|error|, RMSE {rmse:.3f} m", vmax=error_max)
    return fig


def write_figures(summary, config, dataset, frames, folder) -> list[Path]:
    """All figures of the run into ``folder``; a panel that fails is skipped with a warning.

    ``frames`` are the (dataset position, frame id) pairs of the run, in order.
    """
    folder = Path(folder)
    written = []
    if config.plots:
        for backend in config.backends:
            path = folder / f"error_vs_k_{_safe(backend)}.png"
            written.append(plot_error_vs_k(summary, backend, config.samplers, config.ks, path))
    for position, frame_id in frames[: config.figures]:
        try:
            frame, normals, _ = prepare_frame(dataset, position, config.sample_from)
            for backend in config.backends:
                for k in config.ks:
                    name = f"qualitative_{_safe(frame_id)}_{_safe(backend)}_k{k}.png"
                    written.append(
                        qualitative_panel(
                            frame,
                            k,
                            config.samplers,
                            backend,
                            config.seeds[0],
                            config,
                            normals,
                            folder / name,
                        )
                    )
        except Exception as exc:  # a figure must not lose the finished results
            warnings.warn(
                f"no qualitative panel for frame {frame_id}: {type(exc).__name__}: {exc}", stacklevel=2
            )
    return written
