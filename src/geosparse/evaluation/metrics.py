"""The evaluation's metrics: :mod:`geosparse.metrics`, where they live and are documented; this
module keeps the names the evaluation's modules (and older code) import from here."""

from ..metrics import (
    AUSE_STEPS,
    CALIBRATION_NAMES,
    METRIC_NAMES,
    MIN_PREDICTION_M,
    ause,
    calibration_metrics,
    coverage,
    coverage_distance,
    depth_metrics,
    evaluation_mask,
    interval_coverage,
    sample_error,
    sparsification_curves,
    uncertainty_mae_ratio,
)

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
