"""``geosparse.evaluate``: the evaluation from Python in one call, the summary as rows.

The same run as ``geosparse evaluate`` (:func:`~geosparse.evaluation.pipeline.run_evaluation`:
resumable records in ``out/results.jsonl``, ``summary.csv``, ``summary.md``, ``run.json``), with
the settings as keyword arguments and the summary handed back: one row per (backend, K,
sampler), as dicts, and as a pandas DataFrame when pandas is installed.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ConfigError
from ..executors import EXECUTORS, Executor
from ..options import parse_spec
from .config import EvaluationConfig
from .pipeline import run_evaluation
from .report import Summary

if TYPE_CHECKING:
    import pandas

__all__ = ["evaluate", "EvaluationResult"]


@dataclass
class EvaluationResult:
    """What :func:`evaluate` returns; iterating over it, or indexing it, gives ``rows``.

    rows : one dict per (backend, K, sampler): ``backend``, ``k``, ``sampler``, ``n_frames``,
        ``n_records``, ``n_failed``, ``mean_<metric>``, ``std_<metric>`` and the 95 % CI
        bounds ``ci_low_mae`` ... (metres; the metrics of :mod:`geosparse.metrics`).
    comparisons : the paired comparisons against the reference sampler, one dict per
        (backend, K, sampler, metric).
    failures : the failed units' records (each with its ``error``).
    out : the output folder; summary : the full :class:`~geosparse.evaluation.report.Summary`.
    """

    rows: list[dict]
    comparisons: list[dict]
    failures: list[dict]
    out: Path
    summary: Summary

    def __iter__(self) -> Iterator[dict]:
        return iter(self.rows)

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, index):
        return self.rows[index]

    @property
    def dataframe(self) -> pandas.DataFrame | None:
        """The rows as a ``pandas.DataFrame``, or None when pandas is not installed."""
        try:
            import pandas
        except ImportError:
            return None
        return pandas.DataFrame(self.rows)


def evaluate(
    dataset: str,
    *,
    out: str | os.PathLike,
    samplers: Sequence[str] = ("uniform", "geometry"),
    backends: Sequence[str] = ("colorization",),
    k: Sequence[int] | int = (100, 200, 300, 500),
    seeds: Sequence[int] | int = (0, 1, 2),
    dataset_options: dict | None = None,
    frames: Sequence[str] | None = None,
    limit: int | None = None,
    sample_from: str = "depth",
    exclude_sampled: bool = False,
    executor: str | Executor = "local",
    unit_timeout_s: float | None = None,
    figures: int = 0,
    plots: bool = False,
    bootstrap_resamples: int = 10000,
    progress: bool = False,
) -> EvaluationResult:
    """Evaluate every (frame, K, sampler, seed, backend) unit into ``out`` (resumed when it
    holds results) and return the summary.

    Parameters
    ----------
    dataset : a reader's name, with options as a spec if you like (``"nyu:split=test"``,
        ``"npz-folder"``, ``"py:mylab.data:reader"``); ``dataset_options`` are merged over the
        spec's (``{"path": "frames/"}``).
    out : the output folder.
    samplers, backends : specs, built-in, an installed plugin's name or ``py:module:factory``
        (``"geometry:beta=2"``, ``"idw"``, ``"py:mylab.nets:make,checkpoint=net.safetensors"``);
        the first ``uniform`` sampler is the reference of the paired comparisons.
    k, seeds : numbers of sparse points and seeds (one number or several).
    frames, limit : the frame ids to use / the first N of them.
    sample_from, exclude_sampled : as ``geosparse evaluate`` (--sample-from, --exclude-sampled).
    executor : ``"local"``, ``"ray"``, a spec (``"ray:workers=4,gpus_per_worker=1"``) or an
        executor object (:mod:`geosparse.executors`).
    unit_timeout_s : the longest a backend may take on one unit (None: no limit).
    figures, plots : frames with qualitative panels; the error-against-K figures.
    bootstrap_resamples : resamples of the bootstrap CIs.

    Returns
    -------
    :class:`EvaluationResult`: ``rows`` (iterate over it), ``dataframe`` (pandas, when
    installed), ``comparisons``, ``failures``, ``out``.

    Raises :class:`~geosparse.errors.ConfigError` (and its subclasses) for settings that cannot
    be used, before any unit runs; a unit that fails is in ``failures``, not raised.
    """
    name, spec_options = parse_spec(str(dataset))
    config = EvaluationConfig(
        dataset=name,
        dataset_options={**spec_options, **dict(dataset_options or {})},
        ks=_numbers(k, "k"),
        samplers=_specs(samplers, "samplers"),
        backends=_specs(backends, "backends"),
        seeds=_numbers(seeds, "seeds"),
        frames=frames,
        limit=limit,
        sample_from=sample_from,
        exclude_sampled=exclude_sampled,
        figures=figures,
        plots=plots,
        bootstrap_resamples=bootstrap_resamples,
        command=["geosparse.evaluate"],
        progress=progress,
        unit_timeout_s=unit_timeout_s,
    )
    runner = EXECUTORS.build(executor) if isinstance(executor, str) else executor
    summary = run_evaluation(config, out, executor=runner)
    return EvaluationResult(summary.rows, summary.comparisons, summary.failures, Path(out), summary)


def _numbers(values, what: str) -> tuple[int, ...]:
    values = (values,) if isinstance(values, int) and not isinstance(values, bool) else values
    try:
        numbers = tuple(values)
    except TypeError:
        raise ConfigError(f"{what} must be an integer or a list of integers, got {values!r}") from None
    if any(isinstance(v, bool) or int(v) != v for v in numbers):
        raise ConfigError(f"{what} must be integers, got {list(numbers)}")
    return tuple(int(v) for v in numbers)


def _specs(values, what: str) -> tuple[str, ...]:
    if isinstance(values, str):
        return (values,)
    specs = tuple(values)
    if not all(isinstance(v, str) for v in specs):
        raise ConfigError(
            f"{what} must be spec strings (a name, name:key=value, or py:module:factory), got {list(specs)}"
        )
    return specs
