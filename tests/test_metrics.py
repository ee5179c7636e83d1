"""Metrics against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geosparse.errors import InvalidDepthError
from geosparse.evaluation import coverage, depth_metrics, evaluation_mask, sample_error


def test_depth_metrics_by_hand():
    gt = np.array([[1.0, 2.0], [4.0, 0.0]], dtype=np.float32)  # the 0 is not evaluated
    pred = np.array([[1.5, 2.0], [2.0, 9.0]], dtype=np.float32)
    m = depth_metrics(pred, gt)
    # errors 0.5, 0, -2
    assert m["mae"] == pytest.approx(2.5 / 3)
    assert m["rmse"] == pytest.approx(math.sqrt((0.25 + 4.0) / 3))
    # inverse errors (1/km): 1000*(1/1.5-1), 0, 1000*(1/2-1/4)
    inv = [1000 * (1 / 1.5 - 1), 0.0, 1000 * (0.5 - 0.25)]
    assert m["imae"] == pytest.approx(sum(abs(v) for v in inv) / 3)
    assert m["irmse"] == pytest.approx(math.sqrt(sum(v * v for v in inv) / 3))
    assert m["absrel"] == pytest.approx((0.5 / 1 + 0 + 2 / 4) / 3)
    # ratios 1.5, 1, 2: only the exact pixel is within 1.25
    assert m["delta1"] == pytest.approx(1 / 3)


def test_mask_restricts_pixels_and_empty_mask_raises():
    gt = np.array([[1.0, 2.0]], dtype=np.float32)
    pred = np.array([[2.0, 2.0]], dtype=np.float32)
    assert depth_metrics(pred, gt, np.array([[False, True]]))["mae"] == 0.0
    with pytest.raises(InvalidDepthError):
        depth_metrics(pred, gt, np.array([[False, False]]))


def test_non_positive_prediction_gives_finite_inverse_error():
    gt = np.array([[2.0]], dtype=np.float32)
    m = depth_metrics(np.array([[0.0]], dtype=np.float32), gt)
    assert math.isfinite(m["imae"]) and m["imae"] == pytest.approx(1000 * (1 / 1e-3 - 0.5))
    assert m["delta1"] == 0.0


def test_evaluation_mask_combines_gt_crop_and_samples():
    gt = np.array([[1.0, 0.0, 1.0, 1.0]], dtype=np.float32)
    crop = np.array([[True, True, True, False]])
    sampled = np.array([[False, False, True, False]])
    np.testing.assert_array_equal(evaluation_mask(gt, crop, sampled), [[True, False, False, False]])


def test_sample_error_and_coverage_by_hand():
    e = sample_error(np.array([1.0, 2.0, 3.0]), np.array([1.5, 0.0, 2.0]))
    assert e["input_mae"] == pytest.approx(0.75) and e["input_rmse"] == pytest.approx(math.sqrt(0.625))
    assert e["input_n"] == 2
    sampled = np.zeros((1, 5), bool)
    sampled[0, 0] = True
    # distances 0,1,2,3,4 over the mask of the last three pixels
    assert coverage(sampled, np.array([[False, False, True, True, True]])) == pytest.approx(3.0)


def test_delta1_threshold_is_strict_and_symmetric():
    # ratios 1.25 exactly (both ways) are outside δ1 < 1.25; 1.2499 and 1/1.2499 are inside
    gt = np.array([[1.0, 1.25, 1.0, 1.2499]], dtype=np.float64)
    pred = np.array([[1.25, 1.0, 1.2499, 1.0]], dtype=np.float64)
    assert depth_metrics(pred, gt)["delta1"] == pytest.approx(0.5)


def test_mask_never_selects_pixels_without_gt():
    gt = np.array([[2.0, 0.0, 0.5]], dtype=np.float32)
    pred = np.array([[2.5, 7.0, 0.5]], dtype=np.float32)
    m = depth_metrics(pred, gt, np.array([[True, True, True]]))
    assert m["mae"] == pytest.approx(0.25) and m["rmse"] == pytest.approx(math.sqrt(0.125))
    assert m["absrel"] == pytest.approx(0.125)


def test_integer_masks_count_as_boolean():
    # masks read from an image are 0/1 integers
    gt = np.array([[1.0, 2.0, 4.0]], dtype=np.float32)
    crop, sampled = np.array([[1, 1, 0]], np.uint8), np.array([[0, 1, 0]], np.uint8)
    np.testing.assert_array_equal(evaluation_mask(gt, crop, sampled), [[True, False, False]])
    assert depth_metrics(gt + 1, gt, crop)["mae"] == pytest.approx(1.0)
    assert coverage(sampled, crop) == pytest.approx(0.5)


def test_sample_error_without_valid_gt_and_below_one_metre():
    e = sample_error(np.array([0.4, 2.0]), np.array([0.5, 0.0]))  # GT under 1 m counts too
    assert e["input_mae"] == pytest.approx(0.1) and e["input_n"] == 1
    empty = sample_error(np.array([1.0, 2.0]), np.array([0.0, 0.0]))
    assert empty.keys() == {"input_mae", "input_rmse", "input_n"} and empty["input_n"] == 0
    assert math.isnan(empty["input_mae"]) and math.isnan(empty["input_rmse"])


def test_metrics_are_computed_in_float64_for_float32_maps():
    # 1/pred − 1/gt of nearly equal float32 depths cancels: float32 arithmetic loses ~1e-3 of it
    gt = np.full((4, 4), 3.0, dtype=np.float32)
    pred = gt + np.float32(1e-4)
    g, p = 3.0, float(pred[0, 0])
    m = depth_metrics(pred, gt)
    assert m["imae"] == pytest.approx(1000 * abs(1 / p - 1 / g), rel=1e-9)
    assert m["mae"] == pytest.approx(p - g, rel=1e-9)
    e = sample_error(pred.ravel(), gt.ravel())
    assert e["input_mae"] == pytest.approx(p - g, rel=1e-9)


def test_coverage_distance_refuses_no_samples_and_unpaired_coordinates():
    from geosparse.errors import ConfigError
    from geosparse.evaluation.metrics import coverage_distance

    valid = np.ones((4, 5), bool)
    assert coverage_distance(valid, [0], [0]) == pytest.approx(
        np.mean([np.hypot(r, c) for r in range(4) for c in range(5)])
    )
    assert coverage_distance(valid, [1.0, 3.0], [2.0, 4.0]) == coverage_distance(valid, [1, 3], [2, 4])
    for rows, cols in (([], []), ([0, 1], [0]), ([0], [0, 1])):
        with pytest.raises(ConfigError, match="at least one sample"):
            coverage_distance(valid, rows, cols)
