"""Per-frame depth-completion metrics (Marigold-DC / KITTI conventions).

All metrics are computed on the pixels of a boolean mask (valid GT, optionally inside the
Eigen crop, optionally without the sampled pixels) and returned as plain floats:

- ``mae``, ``rmse``: mean absolute and root-mean-square error, metres;
- ``imae``, ``irmse``: the same on inverse depth, 1/km (1000 · |1/pred − 1/gt| with metres);
- ``absrel``: mean |pred − gt| / gt;
- ``delta1``: fraction of pixels with max(pred/gt, gt/pred) < 1.25.

Inverse and ratio metrics use ``max(pred, MIN_PREDICTION_M)`` so that a backend that predicts
0 or a negative depth gets a large, finite error instead of inf.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..errors import ConfigError, InvalidDepthError, ShapeMismatchError

__all__ = ["depth_metrics", "evaluation_mask", "sample_error", "coverage", "coverage_distance", "METRIC_NAMES",
           "MIN_PREDICTION_M"]

METRIC_NAMES = ("mae", "rmse", "imae", "irmse", "absrel", "delta1")
MIN_PREDICTION_M = 1e-3


def evaluation_mask(
    gt: np.ndarray, eval_mask: np.ndarray | None = None, sampled: np.ndarray | None = None
) -> np.ndarray:
    """(H, W) bool: GT > 0, inside ``eval_mask`` if given, outside ``sampled`` if given."""
    mask = np.asarray(gt) > 0
    if eval_mask is not None:
        mask &= np.asarray(eval_mask, dtype=bool)
    if sampled is not None:
        mask &= ~np.asarray(sampled, dtype=bool)
    return mask


def depth_metrics(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """The metrics of :data:`METRIC_NAMES` of ``pred`` against ``gt`` (both (H, W) metres).

    ``mask`` defaults to ``gt > 0``; it must select at least one pixel with GT > 0.
    """
    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    if pred.shape != gt.shape:
        raise ShapeMismatchError(f"prediction {pred.shape} and GT {gt.shape} differ in size")
    mask = gt > 0 if mask is None else np.asarray(mask, dtype=bool) & (gt > 0)
    if not mask.any():
        raise InvalidDepthError("no pixel to evaluate: the GT has no valid pixel inside the mask")
    p, g = pred[mask], gt[mask]
    err = p - g
    p_safe = np.maximum(p, MIN_PREDICTION_M)
    inv_err = 1000.0 * (1.0 / p_safe - 1.0 / g)
    ratio = np.maximum(p_safe / g, g / p_safe)
    return {
        "mae": float(np.mean(np.abs(err))),
        "rmse": float(np.sqrt(np.mean(err**2))),
        "imae": float(np.mean(np.abs(inv_err))),
        "irmse": float(np.sqrt(np.mean(inv_err**2))),
        "absrel": float(np.mean(np.abs(err) / g)),
        "delta1": float(np.mean(ratio < 1.25)),
    }


def sample_error(values: np.ndarray, gt_values: np.ndarray) -> dict[str, float]:
    """MAE and RMSE (metres) of sampled input depths against GT where the GT is valid.

    Returns ``input_mae``, ``input_rmse`` (NaN when no sampled pixel has valid GT) and
    ``input_n`` (how many pixels were compared).
    """
    values, gt_values = np.asarray(values, dtype=np.float64), np.asarray(gt_values, dtype=np.float64)
    ok = gt_values > 0
    if not ok.any():
        return {"input_mae": float("nan"), "input_rmse": float("nan"), "input_n": 0}
    err = values[ok] - gt_values[ok]
    return {
        "input_mae": float(np.mean(np.abs(err))),
        "input_rmse": float(np.sqrt(np.mean(err**2))),
        "input_n": int(ok.sum()),
    }


def coverage(sampled: np.ndarray, mask: np.ndarray) -> float:
    """Mean Euclidean distance (pixels) from the pixels of ``mask`` to their nearest sample.

    Small when the samples cover the evaluated region evenly; ``sampled`` must hold a sample.
    The record-level form of :func:`coverage_distance`.
    """
    sampled = np.asarray(sampled, dtype=bool)
    if not sampled.any():
        raise InvalidDepthError("coverage needs at least one sampled pixel")
    return coverage_distance(mask, *np.nonzero(sampled))


def coverage_distance(valid_mask: np.ndarray, rows, cols) -> float:
    """Mean Euclidean distance, in pixels, from each valid pixel to its nearest sample.

    valid_mask : (H, W) bool, the pixels to cover. rows, cols : (K,) int sample coordinates
    (K ≥ 1). Lower is better coverage; a sampled pixel contributes 0.
    """
    valid_mask = np.asarray(valid_mask, dtype=bool)
    if valid_mask.ndim != 2:
        raise ShapeMismatchError(f"valid_mask must be (H, W), got shape {valid_mask.shape}")
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    if rows.size == 0 or rows.shape != cols.shape:
        raise ConfigError("coverage_distance needs at least one sample and rows, cols of the same length")
    if not valid_mask.any():
        raise ConfigError("coverage_distance needs at least one valid pixel to cover")
    not_sampled = np.ones(valid_mask.shape, dtype=bool)
    not_sampled[rows, cols] = False
    return float(ndimage.distance_transform_edt(not_sampled)[valid_mask].mean())
