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
