"""Depth-edge metrics: iBims-1 boundary errors and band errors on analytic frames, and the harness records."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from geosparse import Intrinsics
from geosparse.completion import register_backend
from geosparse.datasets import Frame, register_dataset
from geosparse.evaluation import EvaluationConfig, run_evaluation
from geosparse.evaluation.edges import (
    EDGE_NAMES,
    MAX_EDGE_DISTANCE_PX,
    band_errors,
    canny_edges,
    depth_boundary_errors,
    discontinuities,
    edge_band,
    edge_metrics,
    normalise_depth,
)
from geosparse.evaluation.records import record_problem
from geosparse.evaluation.runner import RESULTS_FILE


def steps(width: int, height: int = 12, at=(20,), values=(1.0, 2.0)) -> np.ndarray:
    """(height, width) float64: ``values[i]`` m from column ``at[i - 1]`` on (vertical steps)."""
    row = np.full(width, values[0])
    for column, value in zip(at, values[1:]):
        row[column:] = value
    return row[None, :].repeat(height, 0)


FULL = np.ones((12, 40), bool)


# ----------------------------------------------------------------------------- the detector
def test_a_step_gives_one_edge_column_on_the_near_side():
    gt = steps(40)
    edges = canny_edges(normalise_depth(gt, gt, FULL))
    # the step lies between columns 19 and 20; of the two equal maxima the one behind the gradient is kept
    assert set(np.nonzero(edges)[1]) == {19}
    assert edges[:, 19].all()
    assert not canny_edges(np.zeros((12, 40))).any()


def test_normalisation_uses_the_truth_range_and_fills_outside_the_mask():
    gt = steps(6, 2, at=(3,), values=(2.0, 4.0))
    mask = np.ones(gt.shape, bool)
    mask[:, 5] = False
    depth = gt.copy()
    depth[:, 5] = 100.0  # outside the mask: replaced by its nearest neighbour inside (column 4)
    np.testing.assert_array_equal(normalise_depth(depth, gt, mask), np.array([[0, 0, 0, 1, 1, 1]] * 2, float))
    assert normalise_depth(gt, np.full(gt.shape, 3.0), mask) is None  # a constant truth has no range


# ----------------------------------------------------------------------------- iBims-1 boundary errors
@pytest.mark.parametrize("shift", [3, -3, 5])
def test_a_shifted_step_is_off_by_the_shift(shift):
    gt, pred = steps(40), steps(40, at=(20 + shift,))
    eps_acc, eps_comp = depth_boundary_errors(pred, gt, FULL)
    assert eps_acc == pytest.approx(abs(shift), abs=0.5)
    assert eps_comp == pytest.approx(abs(shift), abs=0.5)


def test_a_perfect_prediction_has_zero_boundary_errors():
    gt = steps(40, at=(8, 25), values=(1.0, 2.0, 1.5))
    assert depth_boundary_errors(gt.copy(), gt, FULL) == (0.0, 0.0)


def test_accuracy_counts_only_predicted_edges_within_theta():
    # truth: one step (edge column 9); prediction: that step and another at column 30 (edge 29, 20 px away)
    gt = steps(50, at=(10,))
    pred = steps(50, at=(10, 30), values=(1.0, 2.0, 3.0))
    eps_acc, eps_comp = depth_boundary_errors(pred, gt, np.ones(gt.shape, bool))
    # the far edge is not counted (counting it, truncated or not, would give 5 or 10)
    assert eps_acc == 0.0
    assert eps_comp == 0.0


def test_completeness_truncates_a_missed_edge_at_theta():
    # truth: steps at columns 10 and 30 (edges 9, 29); prediction: the first only
    gt = steps(50, at=(10, 30), values=(1.0, 2.0, 3.0))
    pred = steps(50, at=(10,))
    eps_acc, eps_comp = depth_boundary_errors(pred, gt, np.ones(gt.shape, bool))
    assert eps_acc == 0.0
    # half the true edge pixels at 0, half at 20 px, truncated to θ = 10: mean 5 (acc and comp swapped: 0)
    assert MAX_EDGE_DISTANCE_PX == 10.0
    assert eps_comp == pytest.approx(5.0)


def test_boundary_errors_are_nan_without_a_true_edge_and_theta_without_a_predicted_one():
    flat = np.full((12, 40), 2.0)
    assert all(math.isnan(v) for v in depth_boundary_errors(steps(40), flat, FULL))
    assert all(math.isnan(v) for v in depth_boundary_errors(flat, flat, FULL))
    assert all(math.isnan(v) for v in depth_boundary_errors(flat, flat, np.zeros(flat.shape, bool)))
    # a prediction blurred flat misses every edge: θ, not NaN, so that averaging does not reward it
    assert depth_boundary_errors(np.full((12, 40), 1.5), steps(40), FULL) == (10.0, 10.0)


def test_boundary_errors_look_only_inside_the_mask():
    gt = steps(40)
    mask = FULL.copy()
    mask[:, 30:] = False
    pred = gt.copy()
    pred[:, 33:] = 5.0  # a wrong step outside the mask: no predicted edge there
    assert depth_boundary_errors(pred, gt, mask) == (0.0, 0.0)
    # the truth's step outside the mask is no true edge
    mask[:, 15:] = False
    assert all(math.isnan(v) for v in depth_boundary_errors(steps(40, at=(30,)), gt, mask))


# ----------------------------------------------------------------------------- discontinuities and band
def test_discontinuities_by_hand():
    gt = np.array(
        [
            [
                2.0,
                2.104,
                2.104,
            ],  # 0.104 / 2 = 0.052 > 0.05 (relative to the nearer depth: 0.049 to the farther)
            [2.0, 2.09, 0.0],  # 0.09 / 2 = 0.045: none; the 0 is invalid
            [2.0, 2.0, 2.0],
        ]
    )
    mask = gt > 0
    # vertical pairs: (0,2)-(1,2) has an invalid pixel; (1,1)-(2,1) 0.09 / 2.0: none; (0,1)-(1,1) 0.014 /
    # 2.09: none
    expected = np.array([[True, True, False], [False, False, False], [False, False, False]])
    np.testing.assert_array_equal(discontinuities(gt, mask), expected)
    # the mask drops the pair
    mask[0, 0] = False
    assert not discontinuities(gt, mask).any()


def test_the_band_is_a_euclidean_disk_of_the_radius():
    edges = np.zeros((11, 11), bool)
    edges[5, 5] = True
    rows, cols = np.mgrid[0:11, 0:11]
    np.testing.assert_array_equal(edge_band(edges, 3.0), (rows - 5) ** 2 + (cols - 5) ** 2 <= 9)
    assert edge_band(edges, 3.0).sum() == 29
    np.testing.assert_array_equal(edge_band(edges, 1.5), (rows - 5) ** 2 + (cols - 5) ** 2 <= 2.25)
    assert not edge_band(np.zeros((4, 4), bool)).any()


def test_band_errors_of_a_ramp_across_the_band_by_hand():
    gt = steps(40, height=10)
    # discontinuity pixels: columns 19, 20; the 3-px band: columns 16..23. The prediction ramps
    # linearly from 1 m at column 16 to 2 m at column 23, so its errors there are 0, 1, 2, 3, −3, −2, −1, 0
    # sevenths
    pred = gt.copy()
    pred[:, 16:24] = 1.0 + np.arange(8) / 7.0
    mask = np.ones(gt.shape, bool)
    mask[0, :] = False
    pred[0, :] = 9.0  # outside the mask: would change every field if counted
    fields = band_errors(pred, gt, mask)
    assert fields["mae_edge_band"] == pytest.approx(12 / 56)
    assert fields["rmse_edge_band"] == pytest.approx(math.sqrt(28 / 392))
    assert fields["mae_off_band"] == 0.0 and fields["rmse_off_band"] == 0.0
    pred[5, 2] = 1.5  # one off-band error of 0.5 among the 9·32 off-band pixels
    fields = band_errors(pred, gt, mask)
    assert fields["mae_off_band"] == pytest.approx(0.5 / 288)
    assert fields["mae_edge_band"] == pytest.approx(12 / 56)


def test_band_errors_are_nan_without_a_discontinuity():
    flat = np.full((6, 8), 2.0)
    assert all(math.isnan(v) for v in band_errors(flat + 0.1, flat, np.ones(flat.shape, bool)).values())


def test_edge_metrics_has_every_field():
    gt = steps(40)
    fields = edge_metrics(steps(40, at=(23,)), gt, FULL)
    assert tuple(fields) == EDGE_NAMES
    assert fields["eps_acc"] == fields["eps_comp"] == 3.0
    # GT ≤ 0 is never counted, even inside the mask
    holes = gt.copy()
    holes[:, :] = 0.0
    assert all(math.isnan(v) for v in edge_metrics(gt, holes, FULL).values())


# ----------------------------------------------------------------------------- the harness
H, W = 12, 40
STEP_GT = steps(W, H).astype(np.float32)
FLAT_GT = np.full((H, W), 2.0, np.float32)
EVAL_MASK = np.arange(H)[:, None].repeat(W, 1) >= 1  # row 0 left out


@register_dataset("edge-steps")
def _edge_steps():
    rows, cols = np.mgrid[0:H, 0:W]
    rgb = np.stack([rows * 20, cols * 6, np.full_like(rows, 90)], -1).astype(np.uint8)
    intrinsics = Intrinsics(20.0, 20.0, W / 2, H / 2)
    return [
        Frame("step", rgb, STEP_GT.copy(), STEP_GT.copy(), intrinsics, eval_mask=EVAL_MASK),
        Frame("flat", rgb, FLAT_GT.copy(), FLAT_GT.copy(), intrinsics, eval_mask=EVAL_MASK),
    ]


@register_backend("test-shifted-step")
class _ShiftedStep:
    """The step 3 px late, with a wrong step in row 0 (outside the evaluation mask)."""

    name = "test-shifted-step"

    def complete(self, rgb, sparse, intrinsics=None):
        depth = steps(W, H, at=(23,)).astype(np.float32)
        depth[0] = 5.0
        return depth


def test_records_hold_the_edge_fields(tmp_path):
    config = EvaluationConfig(
        dataset="edge-steps",
        ks=(4,),
        samplers=("uniform",),
        backends=("test-shifted-step",),
        seeds=(0,),
        bootstrap_resamples=20,
        progress=False,
        plots=False,
        figures=0,
    )
    run_evaluation(config, tmp_path)
    records = {r["frame"]: r for r in map(json.loads, (tmp_path / RESULTS_FILE).read_text().splitlines())}
    step, flat = records["step"], records["flat"]
    assert step["status"] == flat["status"] == "ok"
    assert record_problem(step) is None and record_problem(flat) is None
    # row 0 (a 5 m row) would add a horizontal edge and band errors if the mask were ignored
    assert step["eps_acc"] == pytest.approx(3.0, abs=0.5) and step["eps_comp"] == pytest.approx(3.0, abs=0.5)
    # band columns 16..23: columns 20..22 err by 1 m (the step comes 3 px late), the rest is exact
    assert step["mae_edge_band"] == pytest.approx(3 / 8)
    assert step["rmse_edge_band"] == pytest.approx(math.sqrt(3 / 8))
    assert step["mae_off_band"] == 0.0
    # the flat truth has no edge: every field is null in the record, not missing
    assert all(name in flat and flat[name] is None for name in EDGE_NAMES)


# ----------------------------------------------------------------------------- thresholds and directions
def _step_slope() -> float:
    """Largest gradient (units per pixel) of a unit step smoothed by the detector's Gaussian: a
    sampled, normalised kernel of radius round(4σ) and a central difference, written out here."""
    sigma = math.sqrt(2.0)
    x = np.arange(-6, 7)
    kernel = np.exp(-(x**2) / (2 * sigma**2))
    kernel /= kernel.sum()
    row = np.r_[np.zeros(30), np.ones(30)]
    smooth = np.convolve(np.pad(row, 6, mode="edge"), kernel, "valid")
    return float(np.max(smooth[2:] - smooth[:-2]) / 2)


def _step_image(heights) -> np.ndarray:
    """(len(heights), 60) image: 0 left of column 30, ``heights[r]`` from there on in row r."""
    image = np.zeros((len(heights), 60))
    image[:, 30:] = np.asarray(heights, dtype=float)[:, None]
    return image


def test_canny_thresholds_are_slopes_per_pixel():
    from geosparse.evaluation.edges import CANNY_HIGH, CANNY_LOW

    assert (CANNY_LOW, CANNY_HIGH) == (0.1 / 8, 0.2 / 8)
    slope = _step_slope()
    above, below = 1.02 * CANNY_HIGH / slope, 0.98 * CANNY_HIGH / slope
    edges = canny_edges(_step_image([above] * 20))
    assert edges.sum() == 20 and (edges.sum(axis=1) == 1).all()
    assert not canny_edges(_step_image([below] * 20)).any(), "a weak edge alone is dropped"
    assert not canny_edges(_step_image([0.7 * CANNY_HIGH / slope] * 20)).any()
    # the same along the other axis: a horizontal step
    assert canny_edges(_step_image([above] * 20).T).sum() == 20
    assert not canny_edges(_step_image([below] * 20).T).any()


def test_hysteresis_keeps_weak_edges_connected_to_strong_ones_eight_connected():
    from geosparse.evaluation.edges import CANNY_HIGH, CANNY_LOW

    slope = _step_slope()
    strong = 1.5 * CANNY_HIGH / slope
    # the weak half's edge lies one column to the left of the strong half's: they touch diagonally
    # (a weak part just above low is cut off at the seam, where the magnitude dips below low)
    for weak, kept in ((0.7 * CANNY_HIGH / slope, True), (0.98 * CANNY_LOW / slope, False)):
        edges = canny_edges(_step_image([strong] * 20 + [weak] * 20))
        assert edges[:20].sum(axis=1).min() >= 1
        if kept:
            assert (edges[20:].sum(axis=1) >= 1).all(), weak
            assert edges[27:].any() and not edges[27:, 30].any()  # the weak edge, a column over
        else:
            assert not edges[22:].any(), weak


@pytest.mark.parametrize(
    "name, step, on_edge",
    [
        ("vertical", lambda r, c: c >= 15, lambda r, c: c == 14),
        ("horizontal", lambda r, c: r >= 15, lambda r, c: r == 14),
        ("diagonal", lambda r, c: r + c >= 30, lambda r, c: (r + c == 29) | (r + c == 30)),
        ("anti-diagonal", lambda r, c: r - c >= 0, lambda r, c: (r - c == -1) | (r - c == 0)),
    ],
)
def test_edges_of_steps_in_the_four_directions(name, step, on_edge):
    # non-maximum suppression compares along the gradient's direction bin: a step in any of the
    # four directions gives a line (two pixels wide on the diagonals: there the neighbours along
    # the gradient are two diagonals apart)
    rows, cols = np.mgrid[0:30, 0:30]
    edges = canny_edges(step(rows, cols).astype(float))
    inner = (slice(6, 24), slice(6, 24))  # away from the border
    np.testing.assert_array_equal(edges[inner], on_edge(rows, cols)[inner], err_msg=name)


def test_boundary_errors_at_exactly_theta_and_beyond():
    gt = steps(50, at=(10,))  # edge column 9
    # a second predicted step whose edge (column 19) is exactly θ = 10 px away: not counted
    pred = steps(50, at=(10, 20), values=(1.0, 2.0, 3.0))
    assert depth_boundary_errors(pred, gt, np.ones(gt.shape, bool))[0] == 0.0
    # predicted edges, all of them θ or more away: θ
    far = steps(50, at=(30,))
    assert depth_boundary_errors(far, gt, np.ones(gt.shape, bool)) == (10.0, 10.0)


def test_a_truth_with_a_range_but_no_edge_has_no_boundary_errors():
    ramp = np.tile(1.0 + np.arange(100) / 100.0, (12, 1))  # slope 0.01 of its range a pixel < low
    assert not canny_edges(normalise_depth(ramp, ramp, np.ones(ramp.shape, bool))).any()
    assert all(
        math.isnan(v) for v in depth_boundary_errors(steps(100, at=(50,)), ramp, np.ones(ramp.shape, bool))
    )


def test_integer_masks_are_masks():
    gt, pred = steps(40), steps(40, at=(23,))
    mask = FULL.copy()
    mask[:, 32:] = False
    mask[0] = False
    as_int = mask.astype(np.int64)
    assert depth_boundary_errors(pred, gt, as_int) == depth_boundary_errors(pred, gt, mask)
    assert band_errors(pred, gt, as_int) == band_errors(pred, gt, mask)
    assert edge_metrics(pred, gt, as_int) == edge_metrics(pred, gt, mask)


def test_edge_metrics_checks_the_mask_shape_and_drops_invalid_truth():
    from geosparse.errors import ShapeMismatchError

    gt = steps(40)
    with pytest.raises(ShapeMismatchError):
        edge_metrics(gt, gt, np.ones((12, 39), bool))
    with pytest.raises(ShapeMismatchError):
        edge_metrics(gt[:, :39], gt, FULL)
    # a mask that leaves the step out: no true edge, whatever the truth holds outside it
    left = FULL.copy()
    left[:, 15:] = False
    assert all(math.isnan(v) for v in edge_metrics(steps(40, at=(23,)), gt, left).values())
    # GT 0 inside the mask is not counted: the same fields as with those pixels masked out
    holes = gt.copy()
    holes[:, 30:] = 0.0
    pred = steps(40, at=(22,))
    pred[:, 30:] = 7.0
    expected = edge_metrics(pred, holes, holes > 0)
    assert edge_metrics(pred, holes, FULL) == expected
    assert not math.isnan(expected["eps_acc"]) and expected["mae_off_band"] == 0.0


def test_discontinuities_in_both_directions_and_at_the_threshold():
    gt = np.full((6, 6), 2.0)
    gt[4:, :] = 3.0  # a horizontal step between rows 3 and 4
    gt[:, 5] = 4.0  # and a vertical one between columns 4 and 5
    expected = np.zeros((6, 6), bool)
    expected[3:5, :] = True
    expected[:, 4:6] = True
    np.testing.assert_array_equal(discontinuities(gt, np.ones((6, 6), bool)), expected)
    # exactly at the threshold is no discontinuity (binary fractions: no rounding)
    pair = np.array([[1.0, 1.0625]])
    assert not discontinuities(pair, np.ones((1, 2), bool), threshold=0.0625).any()
    assert discontinuities(pair, np.ones((1, 2), bool), threshold=0.0624).all()


def test_band_errors_take_their_threshold_and_radius():
    gt = steps(40, height=10)
    pred = gt + 0.1
    mask = np.ones(gt.shape, bool)
    nan_fields = band_errors(pred, gt, mask, threshold=1.5)  # the 100 % step is below 150 %
    assert set(nan_fields) == set(EDGE_NAMES[2:]) and all(math.isnan(v) for v in nan_fields.values())
    pred[:, 17] = 5.0  # 2 px from the discontinuity pixel 19: inside a band of 3, outside one of 1
    wide, narrow = band_errors(pred, gt, mask), band_errors(pred, gt, mask, radius=1.0)
    assert wide["mae_edge_band"] == pytest.approx((7 * 0.1 + 4.0) / 8)  # columns 16..23 (col 17: 4 m)
    assert narrow["mae_edge_band"] == pytest.approx(0.1)  # columns 18..21
    assert narrow["mae_off_band"] == pytest.approx((35 * 0.1 + 4.0) / 36)


def test_a_band_over_the_whole_mask_leaves_no_off_band_pixel():
    gt = steps(6, height=6, at=(3,))
    fields = band_errors(gt + 0.25, gt, np.ones(gt.shape, bool))
    assert fields["mae_edge_band"] == pytest.approx(0.25) and fields["rmse_edge_band"] == pytest.approx(0.25)
    assert math.isnan(fields["mae_off_band"]) and math.isnan(fields["rmse_off_band"])


def test_the_truth_side_is_computed_once_per_frame_and_never_served_stale(monkeypatch):
    from geosparse.evaluation import edges

    rng = np.random.default_rng(7)
    rows, cols = np.mgrid[0:40, 0:50]
    gt = (2.0 + (cols > 20) + 0.5 * (rows > 25) + 0.01 * rng.random((40, 50))).astype(np.float32)
    mask = rng.random((40, 50)) > 0.1
    preds = [gt + rng.normal(0, s, gt.shape).astype(np.float32) for s in (0.01, 0.2)]
    other = np.full(gt.shape, 3.0, np.float32)

    def fresh(pred, truth, valid):
        edges.edge_metrics(other, other, valid)  # another frame first: nothing of truth's is kept
        return edges.edge_metrics(pred, truth, valid)

    calls = []
    real = edges.canny_edges
    monkeypatch.setattr(edges, "canny_edges", lambda image, *a: calls.append(1) or real(image, *a))
    shared = [edges.edge_metrics(p, gt, mask) for p in preds]
    assert len(calls) == 3  # one frame, two units: the truth's edges once, each prediction's once
    for pred, got in zip(preds, shared, strict=True):
        assert got == fresh(pred, gt, mask)
    changed = gt.copy()
    changed[:, 35:] += 1.0  # another step: other true edges and band
    assert edges.edge_metrics(preds[0], changed, mask) == fresh(preds[0], changed, mask)
    assert edges.edge_metrics(preds[0], changed, mask) != shared[0]
    other_mask = mask.copy()
    other_mask[:, :10] = False
    assert edges.edge_metrics(preds[0], gt, other_mask) == fresh(preds[0], gt, other_mask)


def test_truncated_distances_are_those_of_the_distance_transform():
    from scipy import ndimage

    from geosparse.evaluation.edges import truncated_distances

    rng = np.random.default_rng(3)
    for share, limit in ((0.002, 10.0), (0.02, 10.0), (0.05, 2.5), (0.0, 10.0)):
        features = rng.random((60, 80)) < share
        rows, cols = np.nonzero(rng.random((60, 80)) < 0.3)
        expected = (
            np.minimum(ndimage.distance_transform_edt(~features)[rows, cols], limit)
            if features.any()
            else np.full(rows.size, limit)
        )
        np.testing.assert_array_equal(truncated_distances(features, rows, cols, limit), expected)
