"""Picture of a synthetic scene: what the camera sees, the truth, the sensor and the reliability.

One figure of six panels: the RGB image, the true depth, the materials, the simulated raw
depth with its holes marked, the reliability ``cos^β θ`` the geometry sampler computes from
that raw depth, and the raw depth's error against the truth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.patches import Patch

from ..geometry import DEFAULT_BETA, DEFAULT_NORMALS, reliability
from ..viz import HOLE_COLOUR, new_figure, robust_range, save_figure, show_depth, show_error, show_reliability
from .render import Scene
from .surfaces import MATERIAL_NAMES

__all__ = ["scene_figure", "save_scene_png", "HOLE_COLOUR"]

# HOLE_COLOUR (re-exported): the pictures' one colour of pixels without depth (geosparse.viz)

_MATERIAL_COLOURS = {0: (0.8, 0.8, 0.75), 1: (0.15, 0.15, 0.15), 2: (0.35, 0.55, 0.85), 3: (0.4, 0.9, 0.9)}


def scene_figure(
    scene: Scene,
    raw: np.ndarray,
    *,
    beta: float = DEFAULT_BETA,
    window: int = DEFAULT_NORMALS.window,
    title: str | None = None,
):
    """A matplotlib Figure of ``scene`` and its simulated raw depth ``raw`` ((H, W) m, 0 = hole)."""
    h, w = scene.shape
    holes = raw <= 0
    vmin, vmax = robust_range(scene.depth, raw)  # one range for the truth and the sensor
    fig = new_figure(15.0, 2 * 5.0 * h / w + 1.0)
    ax = fig.add_subplot(2, 3, 1)
    ax.imshow(scene.rgb)
    ax.set_title("RGB")
    ax.set_axis_off()
    show_depth(fig.add_subplot(2, 3, 2), scene.depth, "true depth", vmin=vmin, vmax=vmax)
    ax = fig.add_subplot(2, 3, 3)
    lut = np.array([_MATERIAL_COLOURS.get(i, (1, 0, 0)) for i in range(max(MATERIAL_NAMES) + 1)])
    ax.imshow(lut[scene.material], interpolation="nearest")
    ax.legend(
        handles=[Patch(color=_MATERIAL_COLOURS[i], label=name) for i, name in MATERIAL_NAMES.items()],
        loc="upper center",
        bbox_to_anchor=(0.5, -0.01),
        ncol=len(MATERIAL_NAMES),
        frameon=False,
        fontsize=7,
    )
    ax.set_title("material")
    ax.set_axis_off()
    ax = fig.add_subplot(2, 3, 4)
    show_depth(ax, raw, f"simulated sensor: {holes.mean():.1%} holes", vmin=vmin, vmax=vmax)
    score = (
        reliability(raw, scene.intrinsics, beta=beta, window=window) if (~holes).any() else np.zeros((h, w))
    )
    show_reliability(fig.add_subplot(2, 3, 5), score, f"reliability cos^{beta:g} θ of the sensor depth")
    error = np.where(holes, 0.0, np.abs(raw - scene.depth))
    show_error(
        fig.add_subplot(2, 3, 6),
        np.where(holes, np.nan, error),
        "|sensor − truth|",
        vmax=float(np.percentile(error[~holes], 99)) if (~holes).any() else 0.1,
    )
    if title:
        fig.suptitle(title)
    return fig


def save_scene_png(path, scene: Scene, raw: np.ndarray, **options) -> Path:
    """Write :func:`scene_figure` as a PNG (atomically); returns the path."""
    return save_figure(scene_figure(scene, raw, **options), Path(path))
