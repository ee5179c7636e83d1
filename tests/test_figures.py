"""Figures that read at a glance: each kind rendered on a tiny frame, its structure checked —
labels and units present, titles and legends apart, holes in their own colour, visible points."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest
from matplotlib.colors import to_rgb

from geosparse import viz
from geosparse.evaluation.figures import error_vs_k_figure
from geosparse.evaluation.report import format_p


def _rendered(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3]


def _boxes_apart(fig, artists) -> None:
    renderer = fig.canvas.get_renderer()
    boxes = [a.get_window_extent(renderer) for a in artists if a.get_text()]
    for a, b in combinations(boxes, 2):
        assert not a.overlaps(b), (a, b)


def _pixel_at(fig, ax, x: float, y: float) -> np.ndarray:
    """The rendered colour (0–1) at data point (x, y) of ``ax``."""
    image = _rendered(fig)
    px, py = ax.transData.transform((x, y))
    return image[int(round(image.shape[0] - py)), int(round(px))] / 255.0


def _depth(h=24, w=32):
    depth = np.linspace(1.0, 3.0, h * w, dtype=np.float32).reshape(h, w)
    depth[:, :8] = 0.0  # a band of holes
    return depth


def test_holes_have_a_colour_outside_the_maps_and_a_legend_entry():
    grey = np.array(to_rgb(viz.HOLE_COLOUR))
    for name in (viz.DEPTH_CMAP, viz.ERROR_CMAP, viz.RELIABILITY_CMAP):
        samples = viz.colour_map(name)(np.linspace(0, 1, 256))[:, :3]
        assert np.abs(samples - grey).sum(axis=1).min() > 0.15, name  # far from every colour of it
    fig = viz.new_figure(4, 3)
    ax = fig.add_subplot(1, 1, 1)
    viz.show_depth(ax, _depth())
    assert np.allclose(_pixel_at(fig, ax, 3, 12), grey, atol=0.02)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["no depth"]
    colorbar = fig.axes[-1]
    assert colorbar.get_ylabel() == "depth (m)"


def test_error_map_marks_pixels_without_truth():
    error = np.abs(np.random.default_rng(0).normal(size=(24, 32)))
    error[:, :8] = np.nan
    fig = viz.new_figure(4, 3)
    ax = fig.add_subplot(1, 1, 1)
    viz.show_error(ax, error)
    assert np.allclose(_pixel_at(fig, ax, 3, 12), to_rgb(viz.HOLE_COLOUR), atol=0.02)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["no truth"]
    assert fig.axes[-1].get_ylabel() == "|error| (m)"


def test_robust_range_is_shared_and_ignores_outliers():
    a = np.full((10, 10), 2.0, np.float32)
    a[0, 0] = 100.0  # one far pixel must not flatten the scale
    b = np.full((10, 10), 3.0, np.float32)
    low, high = viz.robust_range(a, b)
    assert low == pytest.approx(2.0) and high == pytest.approx(3.0)
    assert viz.robust_range(np.zeros((3, 3))) == (None, None)


def test_sparse_points_are_markers_and_dense_input_an_overlay():
    rgb = np.full((48, 64, 3), 128, np.uint8)
    fig = viz.new_figure(4, 3)
    ax = fig.add_subplot(1, 1, 1)
    viz.show_samples(ax, rgb, [5, 10, 20], [7, 30, 50])
    (points,) = ax.collections
    assert points.get_sizes()[0] >= 10  # points², visible at any image size
    dense = np.nonzero(np.ones((48, 64)))
    fig = viz.new_figure(4, 3)
    ax = fig.add_subplot(1, 1, 1)
    viz.show_samples(ax, rgb, *dense)
    assert not ax.collections and len(ax.images) == 2  # the image and the validity overlay
    assert "input depth" in ax.get_legend().get_texts()[0].get_text()


def test_sampler_comparison_titles_do_not_overlap():
    rgb = np.zeros((48, 64, 3), np.uint8)
    score = np.random.default_rng(1).random((48, 64))

    class Points:
        rows, cols = np.array([1, 2, 3]), np.array([4, 5, 6])

    labels = ["uniform", "geometry:beta=2", "poisson-disk:weight=geometry", "stratified:weight=geometry"]
    fig = viz.sampler_comparison_figure(rgb, score, dict.fromkeys(labels, Points()), "a long title")
    _rendered(fig)
    _boxes_apart(fig, [ax.title for ax in fig.axes] + [fig._suptitle])


class _Summary:
    def row(self, backend, k, sampler):
        mean = (0.1 + 0.01 * len(sampler)) / k**0.5
        row = {}
        for metric, scale in (("mae", 1.0), ("rmse", 2.0)):
            row.update({f"mean_{metric}": scale * mean, f"ci_low_{metric}": 0.9 * scale * mean})
            row[f"ci_high_{metric}"] = 1.1 * scale * mean
        return row


def test_error_vs_k_has_labelled_axes_and_its_legend_off_the_data():
    fig = error_vs_k_figure(
        _Summary(), "linear", ["uniform", "geometry", "poisson-disk:weight=geometry"], [100, 200]
    )
    _rendered(fig)
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        assert ax.get_xlabel() == "K (sparse points)" and ax.get_ylabel().endswith("(m)")
        assert ax.get_legend() is None
        for legend in fig.legends:
            assert not legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))
    _boxes_apart(fig, [ax.title for ax in fig.axes])


def test_training_curves_have_labelled_axes_and_every_point():
    torch = pytest.importorskip("torch")  # noqa: F841
    from geosparse.learn.train_log import curves_figure

    history = [{"step": s, "loss": 1.0 / s, "samples_per_s": 10.0} for s in range(1, 31)]
    history[-1].update(val_mae=0.2, val_rmse=0.3)
    fig = curves_figure(history)
    loss_ax, val_ax = fig.axes
    assert len(loss_ax.lines[0].get_xdata()) == 30
    for ax in (loss_ax, val_ax):
        assert ax.get_xlabel() == "step" and ax.get_ylabel()
    assert val_ax.get_ylabel().endswith("(m)")


@pytest.mark.parametrize(
    ("p", "text"),
    [(0.0, "< 0.001"), (0.0004, "< 0.001"), (0.001, "0.001"), (0.0456, "0.046"), (float("nan"), "–")],
)
def test_p_values_never_print_as_zero(p, text):
    assert format_p(p) == text
