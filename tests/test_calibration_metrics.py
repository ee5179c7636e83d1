"""Calibration of predictive uncertainty: the metrics by hand, their properties, and the harness records."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geosparse import Intrinsics
from geosparse.completion import Completion, register_backend
from geosparse.datasets import Frame, register_dataset
from geosparse.errors import ConfigError, InvalidDepthError, ShapeMismatchError
from geosparse.evaluation import EvaluationConfig, run_evaluation
from geosparse.evaluation.metrics import (
    CALIBRATION_NAMES,
    ause,
    calibration_metrics,
    interval_coverage,
    sparsification_curves,
    uncertainty_mae_ratio,
)
from geosparse.evaluation.runner import RESULTS_FILE


# ----------------------------------------------------------------------------- sparsification, AUSE
def test_sparsification_of_a_reversed_ranking_by_hand():
    # |error| 1, 2, 3, 4; the uncertainty says the opposite (pixel 0 the most uncertain).
    error = np.array([-1.0, 2.0, -3.0, 4.0])
    uncertainty = np.array([4.0, 3.0, 2.0, 1.0])
    curve, oracle = sparsification_curves(error, uncertainty, [0.0, 0.25, 0.5, 0.75])
    # removing 0, 1, 2, 3 pixels: the curve drops |e| = 1, then 2, then 3: means 2.5, 3, 3.5, 4;
    # the oracle drops 4, then 3, then 2: means 2.5, 2, 1.5, 1
    np.testing.assert_array_equal(curve, [2.5, 3.0, 3.5, 4.0])
    np.testing.assert_array_equal(oracle, [2.5, 2.0, 1.5, 1.0])
    # gaps 0, 1, 2, 3: mean 1.5; with 100 steps each count n = ⌊4·i/100⌋ covers 25 fractions: 1.5 too
    assert ause(error, uncertainty, steps=4) == 1.5
    assert ause(error, uncertainty) == pytest.approx(1.5, abs=1e-12)


def test_ause_is_zero_when_the_uncertainty_ranks_like_the_error():
    error = np.array([0.3, -2.0, 0.1, 1.5, -0.7])
    assert ause(error, np.abs(error)) == 0.0
    assert ause(error, 3.0 * np.abs(error) + 1.0) == 0.0  # only the order counts
    assert ause(error, -np.abs(error)) > 0.0


def test_ause_is_not_negative_by_rounding():
    # the uncertainty removes 0.7 first and, two pixels later, keeps {0.2, 0.1} as the oracle does,
    # so every gap is 0; but after one removal the two curves sum the same four errors in another
    # order, and the raw gap is −5.6e-17
    error, uncertainty = np.array([0.1, 0.2, 0.3, 0.7, 0.6]), np.array([0.0, 1.0, 3.0, 4.0, 2.0])
    curve, oracle = sparsification_curves(error, uncertainty, np.arange(3) / 3)
    assert (curve - oracle).min() < 0
    assert ause(error, uncertainty, steps=3) == 0.0


def test_removed_count_is_the_floor_of_f_n_and_exact_for_decimal_fractions():
    error = np.arange(1.0, 11.0)  # |e| 1..10, uncertainty = |e|
    curve, _ = sparsification_curves(error, error, [0.3, 0.35, 0.95])
    # 0.3·10 is 2.99999… in binary but stands for 3: remove 10, 9, 8, keep 1..7 (mean 4);
    # 0.35·10 = 3.5 → 3 removed; 0.95·10 = 9.5 → 9 removed, keep 1
    np.testing.assert_array_equal(curve, [4.0, 4.0, 1.0])
    # a fraction just below 1 still keeps one pixel
    curve, oracle = sparsification_curves(np.array([1.0, 3.0]), np.array([0.0, 1.0]), [0.99])
    np.testing.assert_array_equal(curve, [1.0])
    np.testing.assert_array_equal(oracle, [1.0])


def test_ties_in_uncertainty_remove_the_earlier_pixel_first():
    # pixels 0 and 1 are equally uncertain: a stable sort removes pixel 0 (|e| 1) first, keeping 5 and 3
    error = np.array([1.0, 5.0, 3.0])
    curve, oracle = sparsification_curves(error, np.array([2.0, 2.0, 1.0]), [0.0, 1 / 3])
    np.testing.assert_array_equal(curve, [3.0, 4.0])
    np.testing.assert_array_equal(oracle, [3.0, 2.0])
    # two removed: the curve keeps |e| 3, the oracle 1; gaps 0, 2, 2
    assert ause(error, np.array([2.0, 2.0, 1.0]), steps=3) == pytest.approx(4 / 3)


def test_ties_follow_pixel_order_in_large_arrays_too():
    # 100 pixels, |e| = their index; the even ones uncertain (1), the odd ones not (0). Removing 25
    # takes the evens 0, 2, …, 48 (an unstable sort would take others): the evens 50..98 (sum 1850)
    # and the odds (sum 2500) stay, mean 4350 / 75 = 58
    error = np.arange(100.0)
    curve, _ = sparsification_curves(error, np.tile([1.0, 0.0], 50), [0.25])
    assert curve[0] == 58.0
    # the ratio ranks the same way: top ⌈0.07·100⌉ = 7 (0.07·100 is 7.000…1 in binary) = evens 0..12,
    # mean 6; bottom 50 = the odds, mean 50
    assert uncertainty_mae_ratio(error, np.tile([1.0, 0.0], 50), top=0.07, bottom=0.5) == pytest.approx(
        6 / 50
    )


def test_fractions_that_are_not_exact_in_binary_count_the_pixels_they_stand_for():
    error = np.arange(100.0)  # uncertainty = |e|
    # 0.29·100 = 28.99…6 in binary: 29 removed (99..71), keep 0..70, mean 35
    curve, _ = sparsification_curves(error, error, [0.29])
    assert curve[0] == 35.0
    # 0.07·100 = 7.00…1: the top 7 (99..93, mean 96) over the bottom 50 (0..49, mean 24.5)
    assert uncertainty_mae_ratio(error, error, top=0.07) == pytest.approx(96 / 24.5)


@settings(max_examples=200, deadline=None)
@given(
    pairs=st.lists(
        st.tuples(
            st.one_of(st.sampled_from([0.0, 0.1, -0.1, 0.3, 1.0]), st.floats(-100, 100)),
            st.one_of(st.sampled_from([0.0, 1.0, 2.0]), st.floats(0, 10)),
        ),
        min_size=1,
        max_size=60,
    ),
    steps=st.integers(1, 120),
)
def test_ause_is_non_negative_and_both_curves_start_at_the_mae(pairs, steps):
    error, uncertainty = (np.array(v) for v in zip(*pairs))
    assert ause(error, uncertainty, steps=steps) >= 0.0
    curve, oracle = sparsification_curves(error, uncertainty, np.arange(steps) / steps)
    assert curve[0] == oracle[0] == np.mean(np.abs(error))
    assert (curve >= oracle - 1e-9 * (1 + np.abs(error).max())).all()


# ----------------------------------------------------------------------------- coverage, ratio
def test_interval_coverage_by_hand_with_the_boundary_inside():
    error = np.array([0.5, -1.0, 2.0, -0.25, 0.0])
    half_width = np.array([1.0, 1.0, 1.5, 0.25, 0.0])
    # inside: 0.5 ≤ 1, |-1| = 1 (boundary), |-0.25| = 0.25 (boundary), 0 = 0 (boundary); 2 > 1.5 is out
    assert interval_coverage(error, half_width) == 0.8
    with pytest.raises(InvalidDepthError, match="negative"):
        interval_coverage(error, -half_width)


def test_uncertainty_mae_ratio_by_hand():
    # ten pixels, listed by decreasing uncertainty 10..1 (then shuffled, so pixel order means nothing)
    abs_error = np.array([4.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.5, 0.5])
    signs = np.array([1, -1, 1, -1, 1, -1, 1, -1, 1, -1])
    uncertainty = np.arange(10.0, 0.0, -1.0)
    shuffle = np.array([3, 7, 0, 9, 5, 1, 8, 2, 6, 4])
    error, uncertainty = (signs * abs_error)[shuffle], uncertainty[shuffle]
    # top ⌈0.1·10⌉ = 1 pixel: |e| 4; bottom ⌈0.5·10⌉ = 5 least uncertain: |e| 0.5 each → 4 / 0.5 = 8
    assert uncertainty_mae_ratio(error, uncertainty) == 8.0
    # top ⌈0.25·10⌉ = 3: (4 + 1 + 1) / 3 = 2; bottom ⌈0.15·10⌉ = 2: 0.5 → 4
    assert uncertainty_mae_ratio(error, uncertainty, top=0.25, bottom=0.15) == pytest.approx(4.0)
    # the whole set on both sides: 1
    assert uncertainty_mae_ratio(error, uncertainty, top=1.0, bottom=1.0) == pytest.approx(1.0)


def test_uncertainty_mae_ratio_is_nan_when_the_certain_pixels_are_exact():
    error = np.array([1.0, 0.0, 0.0])
    assert math.isnan(uncertainty_mae_ratio(error, np.array([3.0, 2.0, 1.0]), top=0.3, bottom=0.6))


# ----------------------------------------------------------------------------- refusals, masked form
@pytest.mark.parametrize(
    "call",
    [
        lambda: ause(np.zeros(3), np.zeros(4)),
        lambda: interval_coverage(np.zeros(3), np.zeros((3, 1))),
        lambda: uncertainty_mae_ratio(np.zeros((2, 2)), np.zeros((2, 2))),
        lambda: sparsification_curves(np.zeros(2), np.zeros(3), [0.0]),
    ],
)
def test_mismatched_shapes_are_refused(call):
    with pytest.raises(ShapeMismatchError):
        call()


@pytest.mark.parametrize(
    "call",
    [
        lambda: ause([], []),
        lambda: interval_coverage([], []),
        lambda: uncertainty_mae_ratio([], []),
        lambda: ause([1.0, np.nan], [1.0, 2.0]),
        lambda: ause([1.0, 2.0], [1.0, np.nan]),
    ],
)
def test_empty_or_nan_input_is_refused(call):
    with pytest.raises(InvalidDepthError):
        call()


@pytest.mark.parametrize(
    "call",
    [
        lambda: sparsification_curves([1.0], [1.0], [1.0]),
        lambda: sparsification_curves([1.0], [1.0], [-0.1]),
        lambda: ause([1.0], [1.0], steps=0),
        lambda: uncertainty_mae_ratio([1.0], [1.0], top=0.0),
        lambda: uncertainty_mae_ratio([1.0], [1.0], bottom=1.5),
    ],
)
def test_fractions_and_steps_out_of_range_are_refused(call):
    with pytest.raises(ConfigError):
        call()


def test_calibration_metrics_count_only_the_pixels_of_the_mask():
    gt = np.array([[2.0, 2.0, 2.0], [0.0, 2.0, 2.0]])  # the 0 is not evaluated
    pred = gt + np.array([[0.25, -0.5, 1.0], [9.0, 0.0, 0.125]])
    hw68 = np.full(gt.shape, 0.25)
    mask = np.array([[True, True, True], [True, True, False]])
    m = calibration_metrics(pred, gt, hw68, None, mask)
    # pixels: errors 0.25, -0.5, 1.0, 0.0 (the GT-0 pixel and the unmasked one are out); 0.25 and 0 inside
    assert set(m) == {"ause_mae", "cover68", "unc_ratio_top10_bottom50"}
    assert m["cover68"] == 0.5
    # equal uncertainties: ranking in pixel order, ratio = |e| of pixel 0 over the last 2: 0.25 / 0.5
    assert m["unc_ratio_top10_bottom50"] == 0.5
    assert m["ause_mae"] == ause(np.array([0.25, -0.5, 1.0, 0.0]), np.full(4, 0.25))
    assert set(calibration_metrics(pred, gt, hw68, hw68)) == set(CALIBRATION_NAMES)
    with pytest.raises(ShapeMismatchError):
        calibration_metrics(pred, gt, hw68[:, :2])
    with pytest.raises(InvalidDepthError):
        calibration_metrics(pred, gt, hw68, None, np.zeros(gt.shape, bool))


# ----------------------------------------------------------------------------- the harness
H, W = 6, 8
# GT 2 m; the evaluation mask leaves out row 0. On the other rows columns 0..5 err by 0.125 m
# with a wide 68 % interval (0.25) and columns 6, 7 by 0.5 m with a narrow one (0.0625); the 95 %
# half-widths equal |error| exactly (boundary: inside). Row 0 errs by 5 m with zero-width
# intervals, so counting it would change every field.
GT = np.full((H, W), 2.0, np.float32)
EVAL_MASK = np.arange(H)[:, None].repeat(W, 1) >= 1
ERROR = np.where(np.arange(W) < 6, 0.125, 0.5).astype(np.float32)[None, :].repeat(H, 0)
ERROR[0] = 5.0
HW68 = np.where(np.arange(W) < 6, 0.25, 0.0625).astype(np.float32)[None, :].repeat(H, 0)
HW68[0] = 0.0
HW95 = np.abs(ERROR).copy()
HW95[0] = 0.0


@register_dataset("calibration-plane")
def _calibration_plane():
    rows, cols = np.mgrid[0:H, 0:W]
    rgb = np.stack([rows * 30, cols * 30, np.full_like(rows, 90)], -1).astype(np.uint8)
    return [Frame("c0", rgb, GT.copy(), GT.copy(), Intrinsics(8.0, 8.0, W / 2, H / 2), eval_mask=EVAL_MASK)]


@register_backend("test-calibrated")
class _Calibrated:
    """A completion that knows its errors: GT + ERROR with the intervals HW68, HW95; 7 bounded."""

    name = "test-calibrated"

    def complete(self, rgb, sparse, intrinsics=None):
        return self.complete_with_uncertainty(rgb, sparse, intrinsics).depth

    def complete_with_uncertainty(self, rgb, sparse, intrinsics=None):
        return Completion(GT + ERROR, HW68.copy(), HW95.copy(), bounded=7)


def _run(tmp_path, k=4, exclude_sampled=False):
    config = EvaluationConfig(
        dataset="calibration-plane",
        ks=(k,),
        samplers=("uniform",),
        backends=("test-calibrated", "nearest"),
        seeds=(0, 1),
        bootstrap_resamples=50,
        progress=False,
        plots=False,
        figures=0,
        exclude_sampled=exclude_sampled,
    )
    summary = run_evaluation(config, tmp_path)
    records = [json.loads(line) for line in (tmp_path / RESULTS_FILE).read_text().splitlines()]
    return summary, {(r["backend"], r["seed"]): r for r in records}


def test_records_hold_the_calibration_of_a_backend_with_intervals(tmp_path):
    summary, records = _run(tmp_path)
    record = records["test-calibrated", 0]
    assert record["status"] == "ok" and record["mae"] == pytest.approx((30 * 0.125 + 10 * 0.5) / 40)
    # 40 pixels in the mask: the 30 of columns 0..5 inside the 68 % interval, the 10 of columns 6, 7 outside
    assert record["cover68"] == 0.75
    assert record["cover95"] == 1.0
    # top ⌈4⌉ most uncertain: |e| 0.125; bottom 20: the ten 0.5 and ten 0.125 → 0.3125; ratio 0.4
    assert record["unc_ratio_top10_bottom50"] == pytest.approx(0.4)
    assert record["ause_mae"] == pytest.approx(ause(ERROR[EVAL_MASK], HW68[EVAL_MASK]), rel=1e-12)
    assert record["ause_mae"] > 0.1  # the narrow intervals sit on the large errors
    assert record["n_bounded"] == 7
    row = summary.row("test-calibrated", 4, "uniform")
    assert row["mean_cover68"] == 0.75 and row["mean_n_bounded"] == 7.0


def test_calibration_counts_the_pixels_of_the_mae_when_sampled_pixels_are_excluded(tmp_path):
    _, records = _run(tmp_path, k=2, exclude_sampled=True)
    for seed in (0, 1):
        record = records["test-calibrated", seed]
        assert record["n_eval_pixels"] in (38, 39)
        # with a of the n pixels left in columns 0..5: MAE = (0.125·a + 0.5·(n − a)) / n, cover68 = a / n;
        # counting the sampled pixels too would give 30 / 40 = 0.75, which no a / 38 or a / 39 equals
        a = round((0.5 - record["mae"]) / 0.375 * record["n_eval_pixels"])
        assert record["cover68"] == pytest.approx(a / record["n_eval_pixels"]) != 0.75


def test_a_backend_without_intervals_keeps_its_record_and_the_report_copes(tmp_path):
    summary, records = _run(tmp_path)
    for seed in (0, 1):
        record = records["nearest", seed]
        assert record["status"] == "ok" and record["n_bounded"] == 0
        assert not set(CALIBRATION_NAMES) & set(record)
    assert math.isnan(summary.row("nearest", 4, "uniform")["mean_cover68"])
    csv = (tmp_path / "summary.csv").read_text().splitlines()
    header = csv[0].split(",")
    cells = {line.split(",")[0]: dict(zip(header, line.split(","))) for line in csv[1:]}
    assert cells["test-calibrated"]["mean_cover95"] == "1.000000"
    assert cells["test-calibrated"]["mean_n_bounded"] == "7.000000"
    assert cells["nearest"]["mean_cover68"] == "–" and cells["nearest"]["mean_n_bounded"] == "0.000000"
    md = (tmp_path / "summary.md").read_text()
    calibrated, nearest = md.split("## Backend `nearest`")
    assert (
        "| delta1 | ause_mae | cover68 | cover95 | coverage | n_bounded | unc_ratio_top10_bottom50 |"
        in calibrated
    )
    # a backend without intervals keeps its columns: no column of "–" for fields it never has
    assert "| delta1 | coverage | n_bounded |" in nearest and "cover68" not in nearest


# ----------------------------------------------------------------------------- pinned by hand
def test_ause_rounding_tolerance_scales_with_the_errors():
    # the rounding case above with errors 1024× larger: the raw gap grows with them, and so
    # must the tolerance that calls it 0
    error, uncertainty = 1024 * np.array([0.1, 0.2, 0.3, 0.7, 0.6]), np.array([0.0, 1.0, 3.0, 4.0, 2.0])
    curve, oracle = sparsification_curves(error, uncertainty, np.arange(3) / 3)
    assert -1e-12 < (curve - oracle).min() < -1e-15
    assert ause(error, uncertainty, steps=3) == 0.0


@pytest.mark.parametrize("steps", [True, 2.0, 0, -1, "3"])
def test_ause_steps_must_be_a_whole_number(steps):
    with pytest.raises(ConfigError, match="whole number of steps"):
        ause(np.array([0.1, 0.2]), np.array([1.0, 2.0]), steps=steps)


def test_calibration_mask_default_and_given_both_drop_invalid_truth():
    # GT below 1 m is valid; GT 0 is not, with or without a mask
    gt = np.array([[0.5, 0.75, 0.0], [0.25, 0.5, 0.5]])
    pred = gt + np.array([[0.125, -0.25, 3.0], [0.0, 0.5, -0.0625]])
    hw68 = np.full(gt.shape, 0.125)
    expected_cover = 3 / 5  # |e| ≤ 0.125: 0.125, 0.0, 0.0625
    assert calibration_metrics(pred, gt, hw68)["cover68"] == pytest.approx(expected_cover)
    full = np.ones(gt.shape, bool)
    assert calibration_metrics(pred, gt, hw68, None, full)["cover68"] == pytest.approx(expected_cover)
    as_int = np.array([[1, 1, 1], [1, 0, 1]])
    assert calibration_metrics(pred, gt, hw68, None, as_int) == calibration_metrics(
        pred, gt, hw68, None, as_int.astype(bool)
    )
    assert calibration_metrics(pred, gt, hw68, None, as_int)["cover68"] == pytest.approx(3 / 4)


def test_calibration_shape_errors_name_the_array():
    gt = np.full((2, 3), 2.0)
    with pytest.raises(ShapeMismatchError, match="prediction"):
        calibration_metrics(gt[:, :2], gt, gt)
    with pytest.raises(ShapeMismatchError, match="cover95"):
        calibration_metrics(gt, gt, gt, gt[:1])


@pytest.mark.parametrize(
    "top, bottom, named", [(0.0, 0.5, "top"), (1.5, 0.5, "top"), (0.1, 0.0, "bottom"), (0.1, 2.0, "bottom")]
)
def test_uncertainty_ratio_shares_out_of_range_name_the_share(top, bottom, named):
    with pytest.raises(ConfigError, match=f"^{named} must be a fraction"):
        uncertainty_mae_ratio(np.array([0.1, 0.2]), np.array([1.0, 2.0]), top=top, bottom=bottom)


def test_a_fraction_just_below_one_keeps_one_pixel():
    error = np.array([0.5, -0.25, 1.0, 0.125])
    curve, oracle = sparsification_curves(error, np.arange(4.0), [np.nextafter(1.0, 0.0)])
    assert curve[0] == 0.5 and oracle[0] == 0.125  # the least uncertain / the smallest error is kept
