"""Per-frame depth-completion metrics (Marigold-DC / KITTI conventions), public as
``geosparse.metrics`` (the evaluation harness uses these; importing this module loads only
NumPy and scipy.ndimage).

All metrics are computed on the pixels of a boolean mask (valid GT, optionally inside the
Eigen crop, optionally without the sampled pixels) and returned as plain floats:

- ``mae``, ``rmse``: mean absolute and root-mean-square error, metres;
- ``imae``, ``irmse``: the same on inverse depth, 1/km (1000 · |1/pred − 1/gt| with metres);
- ``absrel``: mean |pred − gt| / gt;
- ``delta1``: fraction of pixels with max(pred/gt, gt/pred) < 1.25.

Inverse and ratio metrics use ``max(pred, MIN_PREDICTION_M)`` so that a backend that predicts
0 or a negative depth gets a large, finite error instead of inf.

Calibration of a backend's predictive uncertainty (:func:`calibration_metrics`, on the same
pixels; the pure forms take the (N,) errors of the pixels that count):

- ``ause_mae``: area under the sparsification error on MAE, metres (:func:`ause`);
- ``cover68``, ``cover95``: fraction of pixels inside the central 68 % / 95 % predictive
  interval (:func:`interval_coverage`);
- ``unc_ratio_top10_bottom50``: MAE of the 10 % most uncertain pixels over that of the 50 %
  least uncertain (:func:`uncertainty_mae_ratio`).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .errors import ConfigError, InvalidDepthError, ShapeMismatchError

__all__ = [
    "depth_metrics",
    "evaluation_mask",
    "sample_error",
    "coverage",
    "coverage_distance",
    "METRIC_NAMES",
    "MIN_PREDICTION_M",
    "sparsification_curves",
    "ause",
    "interval_coverage",
    "uncertainty_mae_ratio",
    "calibration_metrics",
    "CALIBRATION_NAMES",
    "AUSE_STEPS",
]

METRIC_NAMES = ("mae", "rmse", "imae", "irmse", "absrel", "delta1")
MIN_PREDICTION_M = 1e-3
#: The fields of :func:`calibration_metrics` (``cover95`` only with a 95 % interval).
CALIBRATION_NAMES = ("ause_mae", "cover68", "cover95", "unc_ratio_top10_bottom50")
#: Fractions 0, 1/AUSE_STEPS, …, (AUSE_STEPS − 1)/AUSE_STEPS of the record's ``ause_mae``.
AUSE_STEPS = 100
# f·N of a fraction that is not exact in binary (0.3 · 10 = 2.9999…) is counted as the integer it
# stands for; far below 1/N for any frame size.
_COUNT_TOLERANCE = 1e-9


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

    Examples
    --------
    >>> import numpy as np
    >>> from geosparse.evaluation import depth_metrics
    >>> gt = np.full((2, 2), 2.0)
    >>> pred = np.array([[2.0, 2.5], [2.0, 1.5]])  # errors 0, +0.5, 0, −0.5 m
    >>> m = depth_metrics(pred, gt)
    >>> m["mae"], round(m["rmse"], 4), m["absrel"], m["delta1"]
    (0.25, 0.3536, 0.125, 0.5)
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

    Examples
    --------
    >>> import numpy as np
    >>> from geosparse.evaluation import coverage
    >>> round(coverage(np.eye(3, dtype=bool), np.ones((3, 3), bool)), 4)  # (4·1 + 2·√2) / 9
    0.7587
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


# ----------------------------------------------------------------------------- calibration
def calibration_metrics(
    pred: np.ndarray,
    gt: np.ndarray,
    half_width_68: np.ndarray,
    half_width_95: np.ndarray | None = None,
    mask: np.ndarray | None = None,
) -> dict[str, float]:
    """The calibration fields of :data:`CALIBRATION_NAMES` of ``pred`` against ``gt``.

    pred, gt, half_width_68, half_width_95 : (H, W) float metres; the half-widths of the
        central 68 % / 95 % predictive intervals around ``pred`` (``half_width_95`` None: no
        ``cover95``).
    mask : (H, W) bool, the pixels that count (defaults to ``gt > 0``; always within it), as
        in :func:`depth_metrics`.

    With error = pred − gt on those pixels: ``ause_mae`` = :func:`ause` (``AUSE_STEPS``
    fractions) and ``unc_ratio_top10_bottom50`` = :func:`uncertainty_mae_ratio`, both ranking
    the pixels by ``half_width_68``; ``cover68`` / ``cover95`` = :func:`interval_coverage`.
    Raises :class:`ShapeMismatchError` for arrays of different shapes and
    :class:`InvalidDepthError` when no pixel counts.
    """
    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    widths = {"cover68": half_width_68, "cover95": half_width_95}
    widths = {name: np.asarray(w, dtype=np.float64) for name, w in widths.items() if w is not None}
    for name, array in {"prediction": pred, **widths}.items():
        if array.shape != gt.shape:
            raise ShapeMismatchError(f"{name} {array.shape} and GT {gt.shape} differ in size")
    mask = gt > 0 if mask is None else np.asarray(mask, dtype=bool) & (gt > 0)
    if not mask.any():
        raise InvalidDepthError("no pixel to evaluate: the GT has no valid pixel inside the mask")
    error, uncertainty = pred[mask] - gt[mask], widths["cover68"][mask]
    result = {"ause_mae": ause(error, uncertainty)}
    result.update({name: interval_coverage(error, w[mask]) for name, w in widths.items()})
    result["unc_ratio_top10_bottom50"] = uncertainty_mae_ratio(error, uncertainty, top=0.10, bottom=0.50)
    return result


def sparsification_curves(error, uncertainty, fractions) -> tuple[np.ndarray, np.ndarray]:
    """The sparsification curve of ``uncertainty`` and its oracle, on MAE.

    error : (N,) float, prediction − GT in metres, of the N ≥ 1 pixels that count.
    uncertainty : (N,) float, any unit (only its order matters); larger = less certain; no NaN.
    fractions : (F,) float in [0, 1), the fractions of the pixels removed.

    Returns ``(curve, oracle)``, each (F,) float64 metres: for a fraction f, n = ⌊f·N⌋ pixels
    are removed (floor, so that every f < 1 keeps at least one pixel; f·N within 1e-9 of an
    integer counts as that integer) and the value is the MAE of the N − n pixels kept. ``curve``
    removes the n of largest ``uncertainty``, ``oracle`` the n of largest |error|; ties go in
    pixel order (a stable sort: of equally uncertain pixels the earlier one is removed first).
    At n = 0 both are exactly ``mean(|error|)``.
    """
    error, uncertainty = _pixels(error, uncertainty=uncertainty)
    abs_error = np.abs(error)
    n_removed = _removed_counts(fractions, error.size)
    curve = _kept_mae(abs_error, _most_first(uncertainty), n_removed)
    oracle = _kept_mae(abs_error, _most_first(abs_error), n_removed)
    return curve, oracle


def ause(error, uncertainty, steps: int = AUSE_STEPS) -> float:
    """Area under the sparsification error (AUSE) on MAE, metres.

    error, uncertainty : (N,) as in :func:`sparsification_curves`. steps : int ≥ 1.

    The mean of curve − oracle (:func:`sparsification_curves`) over the fractions 0, 1/steps,
    …, (steps − 1)/steps: the area between the two curves on [0, 1) with a left-point rule
    (Ilg et al. 2018, Poggi et al. 2020 up to the integration rule). 0 when ``uncertainty``
    ranks the pixels as |error| does; never negative, since the oracle keeps the smallest
    errors (a gap below zero by no more than the float64 rounding of the two sums, 2·(N + 1)·ε
    ·max|error|, is counted as 0).
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ConfigError(f"ause needs a whole number of steps ≥ 1, got {steps!r}")
    curve, oracle = sparsification_curves(error, uncertainty, np.arange(steps) / steps)
    gap = curve - oracle
    # the oracle keeps the smallest errors, so a gap below 0 is the rounding of the two sums
    abs_error = np.abs(np.asarray(error, dtype=np.float64))
    rounding = 2 * (abs_error.size + 1) * np.finfo(np.float64).eps * abs_error.max()
    gap[(gap < 0) & (gap >= -rounding)] = 0.0
    return float(gap.mean())


def interval_coverage(error, half_width) -> float:
    """Fraction of pixels whose |error| ≤ ``half_width`` (the boundary counts as inside).

    error : (N,) float, prediction − GT in metres, N ≥ 1. half_width : (N,) float metres ≥ 0,
    the half-width of each pixel's central predictive interval around the prediction.
    """
    error, half_width = _pixels(error, half_width=half_width)
    if (half_width < 0).any():
        raise InvalidDepthError("half_width holds negative values; an interval's half-width is ≥ 0")
    return float(np.mean(np.abs(error) <= half_width))


def uncertainty_mae_ratio(error, uncertainty, top: float = 0.10, bottom: float = 0.50) -> float:
    """MAE of the ``top`` most uncertain pixels over the MAE of the ``bottom`` least uncertain.

    error, uncertainty : (N,) as in :func:`sparsification_curves`. top, bottom : fractions in
    (0, 1]. The pixels are ranked as the sparsification curve removes them (decreasing
    uncertainty, ties in pixel order); the top set is the first ⌈top·N⌉ of that ranking, the
    bottom set its last ⌈bottom·N⌉ (ceil, so each holds a pixel; the two may overlap when
    top + bottom > 1). Above 1 when the uncertainty points at the large errors; NaN when the
    bottom set's MAE is 0.
    """
    error, uncertainty = _pixels(error, uncertainty=uncertainty)
    n_top, n_bottom = _share_count(top, error.size, "top"), _share_count(bottom, error.size, "bottom")
    ranked = np.abs(error)[_most_first(uncertainty)]
    denominator = ranked[error.size - n_bottom :].mean()
    return float(ranked[:n_top].mean() / denominator) if denominator > 0 else float("nan")


def _pixels(error, **others) -> tuple[np.ndarray, ...]:
    """float64 ``error`` (N,), N ≥ 1, finite, and ``others`` of its shape without NaN."""
    error = np.asarray(error, dtype=np.float64)
    if error.ndim != 1:
        raise ShapeMismatchError(f"error must be 1-D, the pixels that count; got shape {error.shape}")
    if error.size == 0:
        raise InvalidDepthError("no pixel to evaluate: the error array is empty")
    if not np.isfinite(error).all():
        raise InvalidDepthError("error holds NaN or inf; evaluate finite predictions on valid GT")
    arrays = [error]
    for name, value in others.items():
        value = np.asarray(value, dtype=np.float64)
        if value.shape != error.shape:
            raise ShapeMismatchError(f"{name} {value.shape} and error {error.shape} differ in shape")
        if np.isnan(value).any():
            raise InvalidDepthError(f"{name} holds NaN; every pixel that counts needs a value")
        arrays.append(value)
    return tuple(arrays)


def _most_first(score: np.ndarray) -> np.ndarray:
    """(N,) int indices by decreasing ``score``; equal scores keep pixel order (stable sort)."""
    return np.argsort(-score, kind="stable")


def _removed_counts(fractions, n: int) -> np.ndarray:
    """(F,) int ⌊f·N⌋ of fractions f in [0, 1), at most N − 1."""
    fractions = np.asarray(fractions, dtype=np.float64)
    if fractions.ndim != 1 or not ((fractions >= 0) & (fractions < 1)).all():
        raise ConfigError(f"fractions removed must be a 1-D sequence in [0, 1), got {fractions!r}")
    return np.minimum(np.floor(fractions * n + _COUNT_TOLERANCE).astype(np.int64), n - 1)


def _share_count(fraction, n: int, name: str) -> int:
    """⌈fraction·N⌉ of a fraction in (0, 1], between 1 and N."""
    if not 0 < fraction <= 1:
        raise ConfigError(f"{name} must be a fraction in (0, 1], got {fraction!r}")
    return int(min(max(np.ceil(fraction * n - _COUNT_TOLERANCE), 1), n))


def _kept_mae(abs_error: np.ndarray, order: np.ndarray, n_removed: np.ndarray) -> np.ndarray:
    """(F,) MAE of the pixels left once the first ``n_removed`` of ``order`` are removed."""
    ranked = abs_error[order]
    tail = np.cumsum(ranked[::-1])[::-1]  # tail[n] = ranked[n:].sum()
    kept = tail[n_removed] / (abs_error.size - n_removed)
    # n = 0 keeps every pixel: their mean in pixel order, so both curves start exactly at the MAE
    kept[n_removed == 0] = np.mean(abs_error)
    return kept
