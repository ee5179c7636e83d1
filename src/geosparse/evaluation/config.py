"""What an evaluation runs: :class:`EvaluationConfig`, and spec strings in one canonical form."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

from ..defaults import COMPARED_SAMPLERS
from ..errors import ConfigError
from ..limits import check_count, check_counts, check_seconds, check_seed_value
from ..options import format_spec, parse_spec

__all__ = [
    "EvaluationConfig",
    "canonical_spec",
    "check_grid",
    "config_dict",
    "SAMPLE_SOURCES",
    "FIXED_SETTINGS",
]

SAMPLE_SOURCES = ("depth", "gt")
#: Settings that change what a record means; a resumed run must keep them.
FIXED_SETTINGS = ("dataset", "dataset_options", "sample_from", "exclude_sampled")


def check_grid(lists: dict[str, tuple], sample_from: str, limit: int | None) -> None:
    """Check the settings that a run over a dataset shares (evaluation, sample-dataset).

    ``lists`` maps a setting's name to its values (``ks`` and ``seeds`` among them): each must
    be non-empty and without repeats; every K a count and every seed a seed
    (:mod:`geosparse.limits`), ``sample_from`` one of :data:`SAMPLE_SOURCES`, ``limit`` None or
    a count. Raises :class:`ConfigError`.
    """
    check_counts(lists["ks"], "every K")
    for seed in lists["seeds"]:
        check_seed_value(seed, "every seed")
    for what, values in lists.items():
        if not values:
            raise ConfigError(f"{what} is empty; give at least one")
        if len(set(values)) != len(values):
            raise ConfigError(f"{what} lists a value twice: {list(values)}")
    if sample_from not in SAMPLE_SOURCES:
        raise ConfigError(f"sample_from must be one of {SAMPLE_SOURCES}, got {sample_from!r}")
    if limit is not None:
        check_count(limit, "limit (frames)")


@dataclass
class EvaluationConfig:
    """What to evaluate.

    Attributes
    ----------
    dataset : registered dataset name; ``dataset_options`` are passed to its reader.
    ks : numbers of sparse points.
    samplers : sampler specs (``"geometry:beta=4"``); the first ``uniform`` one is the
        reference of the paired comparisons (else the first spec).
    backends : completion backend specs.
    seeds : non-negative integer seeds; every (frame, K, sampler) is drawn once per seed.
    frames : frame ids to use (default all); ``limit`` keeps the first N of them.
    sample_from : ``depth`` (the frame's depth to sample from) or ``gt``.
    exclude_sampled : leave the sampled pixels out of the metrics.
    figures : number of frames with qualitative panels (0 = none).
    plots : draw the error-against-K figures.
    bootstrap_resamples : resamples of the bootstrap CIs in the report.
    command : the command line, recorded in run.json.
    progress : show a tqdm progress bar.
    unit_timeout_s : the longest a backend may take to complete one unit, in seconds (None: no
        limit); a unit past it is recorded as failed and the run goes on.
    """

    dataset: str
    dataset_options: dict = field(default_factory=dict)
    ks: Sequence[int] = (100, 200, 300, 500)
    samplers: Sequence[str] = COMPARED_SAMPLERS
    backends: Sequence[str] = ("colorization",)
    seeds: Sequence[int] = (0, 1, 2)
    frames: Sequence[str] | None = None
    limit: int | None = None
    sample_from: str = "depth"
    exclude_sampled: bool = False
    figures: int = 0
    plots: bool = True
    bootstrap_resamples: int = 10000
    command: Sequence[str] | None = None
    progress: bool = True
    unit_timeout_s: float | None = None

    def __post_init__(self) -> None:
        self.ks = check_counts(self.ks, "every K")  # before any int(): 2.5 is no K, 1e30 too many
        self.seeds = tuple(check_seed_value(s, "every seed") for s in self.seeds)
        self.figures = check_count(self.figures, "figures", low=0)
        self.bootstrap_resamples = check_count(self.bootstrap_resamples, "bootstrap_resamples")
        self.samplers = tuple(canonical_spec(s) for s in self.samplers)
        self.backends = tuple(canonical_spec(b) for b in self.backends)
        self.frames = None if self.frames is None else tuple(str(f) for f in self.frames)
        if self.unit_timeout_s is not None:
            self.unit_timeout_s = check_seconds(self.unit_timeout_s, "unit_timeout_s")
        check_grid(
            {"ks": self.ks, "samplers": self.samplers, "backends": self.backends, "seeds": self.seeds},
            self.sample_from,
            self.limit,
        )

    @property
    def reference_sampler(self) -> str:
        return next((s for s in self.samplers if parse_spec(s)[0] == "uniform"), self.samplers[0])

    def fixed_settings(self) -> dict:
        return json.loads(json.dumps({name: getattr(self, name) for name in FIXED_SETTINGS}, default=str))


def canonical_spec(spec: str) -> str:
    """``"geometry: window=7, beta=4"`` → ``"geometry:beta=4,window=7"`` (options sorted)."""
    return format_spec(*parse_spec(str(spec)))


def config_dict(config: EvaluationConfig) -> dict:
    """The config as plain JSON data (for run.json)."""
    return json.loads(json.dumps(asdict(config), default=str))
