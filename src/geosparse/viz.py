"""Pictures: reliability maps, sample overlays, depth and error maps (PNG via matplotlib).

Figures are built with :class:`matplotlib.figure.Figure` directly (no pyplot state), so
they work headless and from worker threads.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .io import atomic_write

__all__ = [
    "new_figure",
    "save_figure",
    "show_reliability",
    "show_samples",
    "show_depth",
    "show_error",
    "depth_to_rgb",
    "save_reliability_png",
    "save_preview_png",
    "save_sampler_comparison_png",
]


def new_figure(width_in: float, height_in: float) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path) -> Path:
    """Write ``fig`` as PNG atomically; returns the path."""
    path = Path(path)
    with atomic_write(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight")
    return path


def show_reliability(
    ax, score: np.ndarray, title: str = r"reliability $\cos^{\beta}\theta$", colorbar: bool = True
):
    """Draw an (H, W) score in [0, 1] (bright = reliable) on ``ax``."""
    im = ax.imshow(score, cmap="inferno", vmin=0.0, vmax=1.0, interpolation="nearest")
    ax.set_title(title)
    ax.set_axis_off()
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.036, pad=0.02)
    return im


def show_samples(ax, background: np.ndarray, rows, cols, title: str = "", color: str = "#00e5ff"):
    """Draw sampled pixels as dots over an RGB image or a depth map."""
    if background.ndim == 2:
        ax.imshow(_masked(background), cmap="viridis", interpolation="nearest")
    else:
        ax.imshow(background, interpolation="nearest")
    ax.scatter(cols, rows, s=5, c=color, edgecolors="black", linewidths=0.3)
    ax.set_title(title or f"{len(rows)} samples")
    ax.set_axis_off()


def show_depth(ax, depth: np.ndarray, title: str = "depth [m]", vmin=None, vmax=None, colorbar=True):
    """Draw a depth map (metres; 0 shown as missing)."""
    im = ax.imshow(_masked(depth), cmap="viridis", vmin=vmin, vmax=vmax, interpolation="nearest")
    ax.set_title(title)
    ax.set_axis_off()
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.036, pad=0.02)
    return im


def show_error(ax, error: np.ndarray, title: str = "|error| [m]", vmax=None, colorbar=True):
    """Draw an absolute-error heat-map (NaN shown as missing)."""
    im = ax.imshow(np.ma.masked_invalid(error), cmap="magma", vmin=0.0, vmax=vmax, interpolation="nearest")
    ax.set_title(title)
    ax.set_axis_off()
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.036, pad=0.02)
    return im


def depth_to_rgb(depth: np.ndarray, vmin=None, vmax=None) -> np.ndarray:
    """(H, W) metres → (H, W, 3) uint8 with the viridis colour map; missing pixels black."""
    from matplotlib import colormaps

    valid = depth > 0
    lo = float(np.min(depth[valid])) if vmin is None and valid.any() else (vmin or 0.0)
    hi = float(np.max(depth[valid])) if vmax is None and valid.any() else (vmax or 1.0)
    norm = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
    rgb = (colormaps["viridis"](norm)[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def save_reliability_png(path, score: np.ndarray, title: str = r"reliability $\cos^{\beta}\theta$") -> Path:
    """A colour-mapped reliability image with a colour bar."""
    h, w = score.shape
    fig = new_figure(7.0, 7.0 * h / w + 0.4)
    show_reliability(fig.add_subplot(1, 1, 1), score, title)
    return save_figure(fig, path)


def save_preview_png(path, background: np.ndarray, rows, cols, title: str = "") -> Path:
    """The RGB image (or depth map) with the sampled points drawn on it."""
    h, w = background.shape[:2]
    fig = new_figure(7.0, 7.0 * h / w + 0.4)
    show_samples(fig.add_subplot(1, 1, 1), background, rows, cols, title)
    return save_figure(fig, path)


def _masked(depth: np.ndarray):
    return np.ma.masked_where(~(depth > 0), depth)


def save_sampler_comparison_png(
    path, rgb: np.ndarray, score: np.ndarray, samples: dict, title: str = ""
) -> Path:
    """One row: the reliability map, then the RGB image with each sampler's points.

    ``samples`` maps a label to a :class:`~geosparse.SparseSample` (or anything with
    ``rows`` and ``cols``).
    """
    h, w = score.shape
    n = 1 + len(samples)
    fig = new_figure(4.2 * n, 4.2 * h / w + 0.6)
    show_reliability(fig.add_subplot(1, n, 1), score)
    for i, (label, s) in enumerate(samples.items(), start=2):
        show_samples(fig.add_subplot(1, n, i), rgb, s.rows, s.cols, f"{label}: {len(s.rows)} points")
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)
