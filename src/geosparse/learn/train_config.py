"""What :func:`~geosparse.learn.training.train` does: :class:`TrainConfig`, and how a run ended.

The settings that define a run (:meth:`TrainConfig.settings`) are stored in its checkpoint; a
resumed run must keep them. The runtime settings (:data:`RUNTIME_SETTINGS`) only change speed
or output.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from ..defaults import DEFAULT_SAMPLER
from ..errors import ConfigError, ModelUnavailableError, Remedy
from ..limits import (
    MAX_PROCESSES,
    MAX_RENDER_SIDE,
    check_count,
    check_counts,
    check_minutes,
    check_seed_value,
)
from ..options import POSITIVE, Range, check_number
from .data import PROTOCOLS
from .model import ModelConfig

__all__ = ["TrainConfig", "TrainResult", "resolve_device", "PRECISIONS", "RUNTIME_SETTINGS"]

PRECISIONS = ("fp32", "bf16")
#: Settings a resumed run must keep (the others only change speed or output).
RUNTIME_SETTINGS = ("out", "device", "workers", "cache", "threads", "progress", "command", "log_every")
#: Rows of train.csv a run of known length aims at (the curve's points), and the most steps
#: between two rows.
TARGET_LOG_ROWS, MOST_STEPS_PER_ROW = 100, 25


@dataclass
class TrainConfig:
    """What :func:`train` does.

    Attributes
    ----------
    out : output folder (resumed when it holds ``last.safetensors``).
    dataset : ``synthetic`` (cached procedural rooms) or any registered reader (``nyu``,
        ``rgbd-folder``, ``marigold-folder``) with ``dataset_options`` (e.g. ``path``).
    samplers : sampler specs; with several, each sample draws one of them uniformly.
    k : (low, high): K drawn uniformly in low..high for every sample.
    protocols : ``gt`` (sparse drawn from the true depth) and/or ``sensor`` (from the
        simulated Kinect's raw depth, or a real dataset's ``depth``); several = a mixture.
    steps / minutes : training length, exactly one of them. ``minutes`` bounds the whole run:
        rendering the synthetic scenes, training, validation and the final files (a resumed
        run continues with what is left of it).
    batch : samples per step. size : (width, height) of the training frames; synthetic
        scenes are rendered at this size, larger frames of other datasets are cropped to it.
    seed : seed of the initial weights and of every random choice of the data.
    augment : random crops (of larger frames), flips and colour augmentation of the training frames.
    photometric : with ``augment``, the colour augmentation imitates real cameras (exposure,
        white balance, blur, noise, JPEG, vignetting, colour dropout:
        :mod:`~geosparse.learn.augment`); False: the mild colour jitter of earlier models.
    uncertainty_weight : weight of the uncertainty channel's Laplace NLL (:func:`laplace_nll`)
        beside the depth's L1 loss; the model must have ``uncertainty`` (the default).
    device : ``cpu`` or ``cuda``.
    scenes, validation_scenes : synthetic scenes for training (dataset seed 1) and for
        validation (dataset seed 2); for another dataset, its last ``validation_scenes``
        frames validate and the others train.
    validate_every, checkpoint_every : in steps; a ``minutes`` run also validates about every
        tenth of its time. log_every : steps between rows of train.csv (default: enough for a
        curve, :func:`log_every_steps`).
    learning_rate, weight_decay : of AdamW. model : the network's shape.
    precision : ``fp32``, or ``bf16`` (bfloat16 autocast of the forward pass: about twice the
        throughput on CPUs with AVX512-BF16/AMX, and on GPUs); validation always runs in fp32.
    workers : DataLoader worker processes (0: load in the training process).
    cache : folder of the rendered scenes (default ``<out>/cache``).
    threads : torch and numba CPU threads, in the training process and in each worker
        (default :func:`~geosparse.threads.plan_threads`: one on a machine of two cores or
        fewer, else the cores split between the training process and the workers).
    """

    out: str
    dataset: str = "synthetic"
    dataset_options: dict = field(default_factory=dict)
    samplers: Sequence[str] = (DEFAULT_SAMPLER,)
    k: tuple[int, int] = (100, 500)
    protocols: Sequence[str] = ("gt",)
    steps: int | None = None
    minutes: float | None = None
    batch: int = 8
    size: tuple[int, int] = (160, 120)
    scales: Sequence[int] = (1,)
    seed: int = 0
    augment: bool = True
    photometric: bool = True
    uncertainty_weight: float = 0.1
    device: str = "cpu"
    scenes: int = 1000
    validation_scenes: int = 32
    validate_every: int = 250
    checkpoint_every: int = 250
    log_every: int | None = None
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    model: ModelConfig = field(default_factory=ModelConfig)
    precision: str = "fp32"
    workers: int = 0
    cache: str | None = None
    threads: int | None = None
    progress: bool = True
    command: Sequence[str] | None = None

    def __post_init__(self) -> None:
        self.samplers = tuple(str(s) for s in self.samplers)
        self.protocols = tuple(str(p) for p in self.protocols)
        self.k = check_counts(self.k, "k")  # no int() first: 2.5 points or 1e30 are refused, not cut
        try:
            self.size = check_counts(self.size, "size", 16, MAX_RENDER_SIDE)
        except (ConfigError, TypeError):
            raise ConfigError(
                f"size must be WIDTH x HEIGHT of at least 16 and at most {MAX_RENDER_SIDE} pixels each, "
                f"got {self.size}"
            ) from None
        self.scales = tuple(self.scales)
        if not self.scales or len(set(self.scales)) < len(self.scales):
            raise ConfigError(f"scales must be distinct positive integers, got {list(self.scales)}")
        self.scales = check_counts(self.scales, "every scale", 1, MAX_RENDER_SIDE // max(self.size))
        if self.scales != (1,) and self.dataset != "synthetic":
            raise ConfigError("scales other than 1 apply to the synthetic dataset only")
        if isinstance(self.model, dict):
            self.model = ModelConfig.from_dict(self.model)
        if (self.steps is None) == (self.minutes is None):
            raise ConfigError("give exactly one of steps and minutes (the training length)")
        if self.steps is not None:
            self.steps = check_count(self.steps, "steps")
        if self.minutes is not None:
            self.minutes = check_minutes(self.minutes)
        if not self.samplers:
            raise ConfigError("give at least one sampler")
        if not self.protocols or any(p not in PROTOCOLS for p in self.protocols):
            raise ConfigError(f"protocols must be among {', '.join(PROTOCOLS)}, got {list(self.protocols)}")
        if len(self.k) != 2 or not self.k[0] <= self.k[1]:
            raise ConfigError(f"k must be a range low-high with 0 < low <= high, got {self.k}")
        if len(self.size) != 2:
            raise ConfigError(f"size must be WIDTH x HEIGHT, got {self.size}")
        crop = self.size[0] * self.size[1]
        if self.k[1] > crop:
            raise ConfigError(
                f"k up to {self.k[1]} is more than the {crop} pixels of a {self.size[0]}x{self.size[1]} "
                "training crop; lower k, or give a larger size",
                remedies=(
                    Remedy("lower k", "k", "lower {flag}"),
                    Remedy("give a larger size", "size", "give a larger {flag}"),
                ),
            )
        for name in (
            "batch",
            "scenes",
            "validation_scenes",
            "validate_every",
            "checkpoint_every",
        ):
            setattr(self, name, check_count(getattr(self, name), name))
        if self.log_every is not None:
            self.log_every = check_count(self.log_every, "log_every")
        self.seed = check_seed_value(self.seed)
        if not (
            isinstance(self.uncertainty_weight, (int, float))
            and math.isfinite(self.uncertainty_weight)
            and self.uncertainty_weight >= 0
        ):
            raise ConfigError(f"uncertainty_weight must be a number >= 0, got {self.uncertainty_weight!r}")
        if self.uncertainty_weight > 0 and not self.model.uncertainty:
            raise ConfigError(
                "uncertainty_weight > 0 needs a model with uncertainty; set it to 0 for a model without"
            )
        self.learning_rate = check_number(self.learning_rate, "learning_rate", POSITIVE)
        self.weight_decay = check_number(self.weight_decay, "weight_decay", Range(0.0))
        self.workers = check_count(self.workers, "workers", 0, MAX_PROCESSES)
        if self.threads is not None:
            self.threads = check_count(self.threads, "threads", 1, MAX_PROCESSES)
        if self.precision not in PRECISIONS:
            raise ConfigError(f"precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}")
        if self.device not in ("cpu", "cuda") and not str(self.device).startswith("cuda:"):
            raise ConfigError(f"device must be cpu or cuda, got {self.device!r}")

    def settings(self) -> dict:
        """The settings that define the run (JSON), the ones a resumed run must keep."""
        data = asdict(self)
        data["model"] = self.model.to_dict()
        return json.loads(json.dumps({k: v for k, v in data.items() if k not in RUNTIME_SETTINGS}))


@dataclass
class TrainResult:
    """How a call of :func:`train` ended."""

    out_dir: Path
    steps: int
    best_val_mae: float
    best_step: int | None
    resumed_from: int
    files: dict = field(default_factory=dict)


def resolve_device(name: str) -> torch.device:
    """The torch device for ``cpu``/``cuda``; :class:`ModelUnavailableError` without CUDA."""
    if str(name).startswith("cuda") and not torch.cuda.is_available():
        raise ModelUnavailableError(f"device {name!r} asked for, but torch sees no CUDA GPU; use device=cpu")
    return torch.device(name)


def log_every_steps(config: TrainConfig) -> int:
    """Steps between two rows of train.csv: ``config.log_every``, or for a run of ``steps``
    about :data:`TARGET_LOG_ROWS` rows (at most :data:`MOST_STEPS_PER_ROW` steps apart), so that
    every run's curve has points enough; a ``minutes`` run also logs on time
    (:func:`log_every_seconds`)."""
    if config.log_every is not None:
        return config.log_every
    if config.steps is not None:
        return max(1, min(MOST_STEPS_PER_ROW, config.steps // TARGET_LOG_ROWS))
    return MOST_STEPS_PER_ROW


def log_every_seconds(config: TrainConfig) -> float | None:
    """Seconds between two rows of a ``minutes`` run (about :data:`TARGET_LOG_ROWS` of them,
    at most four a second); None for a run of ``steps`` (logged by step alone: deterministic)."""
    if config.minutes is None or config.log_every is not None:
        return None
    return max(0.25, 60.0 * config.minutes / TARGET_LOG_ROWS)
