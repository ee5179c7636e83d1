"""The evaluation harness: metrics, paired statistics, the resumable runner, its report and figures.

Imports run one way: ``config`` → ``units`` → ``runner`` (records) → ``report`` (summaries) →
``figures``, tied together by ``pipeline`` (:func:`run_evaluation`) and, for Python callers, by
``front`` (:func:`evaluate`, ``geosparse.evaluate``: the summary as rows); ``sample_dataset`` writes
the units' sparse inputs to disk with the runner's machinery. Both take an executor
(:mod:`geosparse.executors`; :mod:`geosparse.distributed` for Ray).
"""

from .config import EvaluationConfig
from .front import EvaluationResult, evaluate
from .metrics import METRIC_NAMES, coverage, depth_metrics, evaluation_mask, sample_error
from .pipeline import run_evaluation
from .report import Summary, build_summary
from .runner import UnitContext, register_measure
from .statistics import PairedComparison, compare_paired, paired_bootstrap_ci, wilcoxon_p
from .units import unit_rng

__all__ = [
    "EvaluationConfig",
    "evaluate",
    "EvaluationResult",
    "run_evaluation",
    "Summary",
    "build_summary",
    "UnitContext",
    "register_measure",
    "unit_rng",
    "depth_metrics",
    "evaluation_mask",
    "sample_error",
    "coverage",
    "METRIC_NAMES",
    "PairedComparison",
    "compare_paired",
    "paired_bootstrap_ci",
    "wilcoxon_p",
]
