"""Pictures: reliability maps, sample overlays, depth and error maps (PNG via matplotlib).

Figures are built with :class:`matplotlib.figure.Figure` directly (no pyplot state), so
they work headless and from worker threads.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .io import atomic_write

__all__ = [
    "HOLE_COLOUR",
    "new_figure",
    "colour_map",
    "robust_range",
    "panel_title",
    "hole_legend",
    "save_figure",
    "show_reliability",
    "show_samples",
    "show_depth",
    "show_error",
    "depth_to_rgb",
    "save_reliability_png",
    "save_preview_png",
    "save_sampler_comparison_png",
    "sampler_comparison_figure",
]


#: Colour of the pixels without depth (or without truth) in every picture: a neutral grey, in
#: none of the colour maps used (viridis for depth, magma for errors, inferno for reliability),
#: with a legend entry wherever it appears.
HOLE_COLOUR = "#8f8f8f"
DEPTH_CMAP, ERROR_CMAP, RELIABILITY_CMAP = "viridis", "magma", "inferno"
#: Percentiles of the colour range of depth maps: robust to a few far or near pixels.
RANGE_PERCENTILES = (2.0, 98.0)
#: Marker of a sparse point: its area in points² (visible at the figure's size, whatever the
#: image's resolution), fill and edge.
MARKER_AREA, MARKER_COLOUR, MARKER_EDGE = 14.0, "#00e5ff", "black"
#: Above this share of the pixels the points are a dense input (a raw depth map): drawn as a
#: validity overlay rather than as markers.
DENSE_SHARE = 0.02
#: Titles longer than this many characters are wrapped, so neighbouring panels' titles never meet.
TITLE_WIDTH = 32


def new_figure(width_in: float, height_in: float) -> Figure:
    """A headless figure with constrained layout (titles, colour bars and legends kept apart)."""
    fig = Figure(figsize=(width_in, height_in), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path) -> Path:
    """Write ``fig`` as PNG atomically; returns the path."""
    path = Path(path)
    with atomic_write(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    return path


def colour_map(name: str):
    """The named colour map with :data:`HOLE_COLOUR` for masked (missing) pixels."""
    from matplotlib import colormaps

    return colormaps[name].with_extremes(bad=HOLE_COLOUR)


def robust_range(*maps: np.ndarray) -> tuple[float | None, float | None]:
    """The colour range shared by the panels of one frame: the 2nd–98th percentile of the valid
    (finite, > 0) pixels of all ``maps`` together; (None, None) without any."""
    values = [m[np.isfinite(m) & (m > 0)] for m in maps if m is not None]
    values = np.concatenate([v.ravel() for v in values]) if values else np.zeros(0)
    if values.size == 0:
        return None, None
    low, high = np.percentile(values, RANGE_PERCENTILES)
    return float(low), float(max(high, low + 1e-6))


def panel_title(ax, text: str) -> None:
    """A panel title, wrapped to :data:`TITLE_WIDTH` characters."""
    ax.set_title(textwrap.fill(text, TITLE_WIDTH), fontsize=9)


def hole_legend(ax, label: str = "no depth") -> None:
    """A legend entry for :data:`HOLE_COLOUR`, under the panel (never over the data)."""
    from matplotlib.patches import Patch

    handle = Patch(facecolor=HOLE_COLOUR, edgecolor="black", linewidth=0.5, label=label)
    ax.legend(handles=[handle], loc="upper center", bbox_to_anchor=(0.5, -0.01), frameon=False, fontsize=8)


def show_reliability(
    ax, score: np.ndarray, title: str = r"reliability $\cos^{\beta}\theta$", colorbar: bool = True
):
    """Draw an (H, W) score in [0, 1] (bright = reliable) on ``ax``."""
    im = ax.imshow(score, cmap=colour_map(RELIABILITY_CMAP), vmin=0.0, vmax=1.0, interpolation="nearest")
    panel_title(ax, title)
    ax.set_axis_off()
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.02, label="reliability (0–1)")
    return im


def show_samples(ax, background: np.ndarray, rows, cols, title: str = "", color: str = MARKER_COLOUR):
    """Sampled pixels over an RGB image or a depth map: markers, or for a dense input (more than
    :data:`DENSE_SHARE` of the pixels) a validity overlay."""
    rows, cols = np.asarray(rows), np.asarray(cols)
    if background.ndim == 2:
        vmin, vmax = robust_range(background)
        ax.imshow(
            _masked(background), cmap=colour_map(DEPTH_CMAP), vmin=vmin, vmax=vmax, interpolation="nearest"
        )
    else:
        ax.imshow(background, interpolation="nearest")
    h, w = background.shape[:2]
    if rows.size > DENSE_SHARE * h * w:
        overlay = np.zeros((h, w, 4), np.float32)
        overlay[rows, cols] = (*_rgb(color), 0.55)
        ax.imshow(overlay, interpolation="nearest")
        label = f"input depth ({rows.size} pixels)"
        from matplotlib.patches import Patch

        handle = Patch(facecolor=color, alpha=0.55, label=label)
    else:
        ax.scatter(cols, rows, s=MARKER_AREA, c=color, edgecolors=MARKER_EDGE, linewidths=0.5, label="sample")
        handle = None
    panel_title(ax, title or f"{rows.size} samples")
    ax.set_axis_off()
    if handle is not None:
        ax.legend(
            handles=[handle], loc="upper center", bbox_to_anchor=(0.5, -0.01), frameon=False, fontsize=8
        )


def show_depth(ax, depth: np.ndarray, title: str = "depth", vmin=None, vmax=None, colorbar=True):
    """Draw a depth map in metres; pixels without depth (0) in :data:`HOLE_COLOUR`, with a legend
    entry. The colour range is the robust range of this map unless given (share it between the
    panels of a frame: :func:`robust_range`)."""
    if vmin is None or vmax is None:
        vmin, vmax = robust_range(depth)
    im = ax.imshow(_masked(depth), cmap=colour_map(DEPTH_CMAP), vmin=vmin, vmax=vmax, interpolation="nearest")
    panel_title(ax, title)
    ax.set_axis_off()
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.02, label="depth (m)")
    if not (depth > 0).all():
        hole_legend(ax)
    return im


def show_error(ax, error: np.ndarray, title: str = "|error|", vmax=None, colorbar=True):
    """Draw an absolute-error heat-map in metres; NaN (no truth) in :data:`HOLE_COLOUR`."""
    finite = np.isfinite(error)
    if vmax is None:
        vmax = float(np.percentile(error[finite], RANGE_PERCENTILES[1])) if finite.any() else 1.0
    im = ax.imshow(
        np.ma.masked_invalid(error), cmap=colour_map(ERROR_CMAP), vmin=0.0, vmax=vmax, interpolation="nearest"
    )
    panel_title(ax, title)
    ax.set_axis_off()
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.02, label="|error| (m)")
    if not finite.all():
        hole_legend(ax, "no truth")
    return im


def depth_to_rgb(depth: np.ndarray, vmin=None, vmax=None) -> np.ndarray:
    """(H, W) metres → (H, W, 3) uint8 with the viridis colour map over the robust range (unless
    given); missing pixels in :data:`HOLE_COLOUR`."""
    valid = depth > 0
    if vmin is None or vmax is None:
        lo, hi = robust_range(depth)
        vmin, vmax = (
            (0.0, 1.0) if lo is None else (lo if vmin is None else vmin, hi if vmax is None else vmax)
        )
    norm = np.clip((depth - vmin) / max(vmax - vmin, 1e-6), 0, 1)
    rgb = (colour_map(DEPTH_CMAP)(norm)[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = (np.array(_rgb(HOLE_COLOUR)) * 255).round().astype(np.uint8)
    return rgb


def _rgb(colour: str) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    return to_rgb(colour)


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
    return save_figure(sampler_comparison_figure(rgb, score, samples, title), path)


def sampler_comparison_figure(rgb: np.ndarray, score: np.ndarray, samples: dict, title: str = "") -> Figure:
    """The figure of :func:`save_sampler_comparison_png`."""
    h, w = score.shape
    n = 1 + len(samples)
    fig = new_figure(4.2 * n, 4.2 * h / w + 0.9)
    show_reliability(fig.add_subplot(1, n, 1), score)
    for i, (label, s) in enumerate(samples.items(), start=2):
        show_samples(fig.add_subplot(1, n, i), rgb, s.rows, s.cols, f"{label}: {len(s.rows)} points")
    if title:
        fig.suptitle(textwrap.fill(title, 100))
    return fig
