"""Training the depth-completion network: :func:`train` with a :class:`TrainConfig`.

The output folder holds ``last.safetensors`` (model, optimizer and position, written every
``checkpoint_every`` steps, at the end and on Ctrl-C), ``best.safetensors`` (the model with
the lowest validation MAE so far), ``train.csv``, ``curves.png`` and ``run.json``; every file
is written atomically. Running the same configuration into the same folder resumes from
``last.safetensors``. The output folder, and the scene cache folder when one is given, are
checked before anything is rendered or trained (:class:`~geosparse.outputs.OutputSet`: not the
dataset's own folder, not a file, writable); a run that fails before it writes leaves no folder
it created behind, and a second run into a folder that one is writing to is refused.

Reproducibility: the model's initial weights come from ``seed``; the order of the training
frames in epoch e from ``(seed, e)``; each sample's crop, sampler, K, sparse pixels, flip and
colour jitter from ``(seed, e, index)`` (:class:`~geosparse.learn.data.TrainingTransform`),
independent of DataLoader workers. The batches of a step are therefore a pure function of the
step, and a resumed run needs only the weights, the optimizer's state and the step: on CPU it
ends with exactly the weights of an uninterrupted run. The learning rate follows a warm-up and
a cosine decay over ``steps``; with ``minutes`` instead, over the elapsed training time, so
the number of steps (and the weights) depend on the machine's speed.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import platform
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader
from tqdm import tqdm

from ..datasets import open_dataset
from ..errors import ConfigError, ModelUnavailableError, Remedy
from ..io import atomic_write
from ..limits import (
    MAX_PROCESSES,
    MAX_RENDER_SIDE,
    check_count,
    check_counts,
    check_minutes,
    check_seed_value,
)
from ..options import POSITIVE, Range, check_number
from ..outputs import OutputSet, exclusive
from ..samplers import resolved_sampler_spec
from ..torch import FrameDataset
from .checkpoint import read_checkpoint, save_checkpoint
from .data import (
    PROTOCOLS,
    TRAIN_SCENE_SEED,
    VALIDATION_SCENE_SEED,
    Concatenated,
    SampleFrom,
    SceneCache,
    TrainingTransform,
    check_held_out,
    check_samplers,
)
from .model import DepthCompletionNet, ModelConfig, laplace_nll, parameter_count, sparse_scale

__all__ = [
    "TrainConfig",
    "TrainResult",
    "train",
    "learning_rate",
    "masked_l1",
    "training_loss",
    "validate",
    "interval_quantiles",
    "resolve_device",
]

LAST, BEST = "last.safetensors", "best.safetensors"
PRECISIONS = ("fp32", "bf16")
CSV_FIELDS = ("step", "epoch", "loss", "val_mae", "val_rmse", "lr", "samples_per_s", "elapsed_s")
#: Seed of the validation samples: the same inputs for every training seed, so runs compare.
VALIDATION_SEED = 0
WARMUP_FRACTION, FINAL_LR_FRACTION = 0.03, 0.05
_ORDER_STREAM = 11
#: Settings a resumed run must keep (the others only change speed or output).
_RUNTIME_SETTINGS = ("out", "device", "workers", "cache", "threads", "progress", "command")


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
    steps / minutes : training length, exactly one of them.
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
    validate_every, checkpoint_every, log_every : in steps.
    learning_rate, weight_decay : of AdamW. model : the network's shape.
    precision : ``fp32``, or ``bf16`` (bfloat16 autocast of the forward pass: about twice the
        throughput on CPUs with AVX512-BF16/AMX, and on GPUs); validation always runs in fp32.
    workers : DataLoader worker processes (0: load in the training process).
    cache : folder of the rendered scenes (default ``<out>/cache``).
    threads : torch CPU threads (default: torch's choice).
    """

    out: str
    dataset: str = "synthetic"
    dataset_options: dict = field(default_factory=dict)
    samplers: Sequence[str] = ("uniform",)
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
    log_every: int = 25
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
            "log_every",
        ):
            setattr(self, name, check_count(getattr(self, name), name))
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
        return json.loads(json.dumps({k: v for k, v in data.items() if k not in _RUNTIME_SETTINGS}))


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


def learning_rate(base: float, progress: float) -> float:
    """Linear warm-up over the first 3 % of training, then cosine decay to 5 % of ``base``."""
    if progress < WARMUP_FRACTION:
        return base * (progress + 1e-3) / WARMUP_FRACTION
    t = min(1.0, (progress - WARMUP_FRACTION) / (1.0 - WARMUP_FRACTION))
    return base * (FINAL_LR_FRACTION + (1.0 - FINAL_LR_FRACTION) * 0.5 * (1.0 + math.cos(math.pi * t)))


def masked_l1(prediction: torch.Tensor, gt: torch.Tensor, sparse: torch.Tensor) -> torch.Tensor:
    """Mean |prediction − gt| / s over the pixels with gt > 0, s the sample's sparse median.

    Dividing by s makes the loss scale-free, like the network's inputs.
    """
    valid = gt > 0
    error = (prediction - gt).abs() / sparse_scale(sparse)
    return error[valid].mean()


def training_loss(
    prediction: torch.Tensor,
    log_scale: torch.Tensor | None,
    gt: torch.Tensor,
    sparse: torch.Tensor,
    uncertainty_weight: float,
) -> torch.Tensor:
    """:func:`masked_l1` of the depth plus ``uncertainty_weight`` × the Laplace NLL of its
    uncertainty channel (:func:`~geosparse.learn.model.laplace_nll`), in float32."""
    loss = masked_l1(prediction.float(), gt, sparse)
    if log_scale is not None and uncertainty_weight > 0:
        loss = loss + uncertainty_weight * laplace_nll(prediction.float(), log_scale.float(), gt)
    return loss


# ----------------------------------------------------------------------------- data
@dataclass
class _Data:
    train: _Parts
    validation: list[dict]
    description: dict


class _Parts(torch.utils.data.Dataset):
    """Several :class:`FrameDataset` one after the other (one per scale), with a shared epoch."""

    def __init__(self, parts: Sequence[FrameDataset]):
        self.parts = list(parts)
        self.offsets = np.cumsum([0] + [len(p) for p in self.parts])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getitem__(self, index: int) -> dict:
        part = int(np.searchsorted(self.offsets, index, side="right")) - 1
        return self.parts[part][int(index) - int(self.offsets[part])]

    def set_epoch(self, epoch: int) -> None:
        for part in self.parts:
            part.set_epoch(epoch)


def _open(config: TrainConfig) -> Sequence:
    """The frames of a dataset other than ``synthetic``."""
    try:
        return open_dataset(config.dataset, **config.dataset_options)
    except TypeError as exc:
        raise ConfigError(
            f"dataset {config.dataset!r} does not take the options {config.dataset_options}: {exc}"
        ) from None


def scale_k_range(k: tuple[int, int], scale: int) -> tuple[int, int]:
    """K per crop of a frame rendered ``scale`` times larger: the density of K over the whole frame."""
    return max(1, round(k[0] / scale**2)), max(1, round(k[1] / scale**2))


def _parts(config: TrainConfig, frames) -> tuple[list, list, dict]:
    """(frames, K range) of every training and validation part, and a description."""
    width, height = config.size
    if config.dataset == "synthetic":
        if config.dataset_options:
            raise ConfigError(
                f"the synthetic training data takes no dataset options, got {config.dataset_options}"
            )
        cache_root = Path(config.cache) if config.cache else Path(config.out) / "cache"
        train, val, sizes = [], [], []
        for scale in config.scales:
            k = scale_k_range(config.k, scale)
            train_cache = SceneCache(cache_root, TRAIN_SCENE_SEED, width * scale, height * scale)
            val_cache = SceneCache(cache_root, VALIDATION_SCENE_SEED, width * scale, height * scale)
            if scale == config.scales[0]:
                check_held_out(train_cache.scene_seeds(config.scenes))
            train_cache.ensure(config.scenes, config.progress)
            val_cache.ensure(config.validation_scenes, config.progress)
            train.append((Concatenated([train_cache.frames(config.scenes, p) for p in config.protocols]), k))
            val.append(
                (Concatenated([val_cache.frames(config.validation_scenes, p) for p in config.protocols]), k)
            )
            sizes.append(f"{width * scale}x{height * scale} (K {k[0]}-{k[1]} per {width}x{height} crop)")
        description = {
            "train": f"synthetic dataset seed {TRAIN_SCENE_SEED}, frames 0..{config.scenes - 1}, at "
            + ", ".join(sizes),
            "validation": f"synthetic dataset seed {VALIDATION_SCENE_SEED}, frames "
            "0..{config.validation_scenes - 1}",
        }
        return train, val, description
    n_val = config.validation_scenes
    if len(frames) <= n_val:
        raise ConfigError(
            f"dataset {config.dataset!r} has {len(frames)} frames; training needs more than the "
            f"{n_val} validation frames (lower validation_scenes)",
            remedies=(Remedy("lower validation_scenes", "validation_scenes", "lower {flag}"),),
        )
    train_part = _Slice(frames, 0, len(frames) - n_val)
    val_part = _Slice(frames, len(frames) - n_val, len(frames))
    train = [(Concatenated([SampleFrom(train_part, p) for p in config.protocols]), config.k)]
    val = [(Concatenated([SampleFrom(val_part, p) for p in config.protocols]), config.k)]
    description = {
        "train": f"{config.dataset} frames 0..{len(frames) - n_val - 1}",
        "validation": f"{config.dataset} frames {len(frames) - n_val}..{len(frames) - 1}",
    }
    return train, val, description


class _Slice(Sequence):
    def __init__(self, frames, start: int, stop: int):
        self.frames, self.start, self.stop = frames, start, stop

    def __len__(self) -> int:
        return self.stop - self.start

    def __getitem__(self, index: int):
        if not 0 <= index < len(self):
            raise IndexError(index)
        return self.frames[self.start + index]


def _build_data(config: TrainConfig, multiple: int, frames) -> _Data:
    prefill = config.model.prefill
    train_parts, val_parts, description = _parts(config, frames)
    train = _Parts(
        [
            FrameDataset(
                part,
                TrainingTransform(
                    config.samplers,
                    k,
                    config.size,
                    multiple,
                    seed=_part_seed(config.seed, i),
                    augment=config.augment,
                    photometric=config.photometric,
                    prefill=prefill,
                ),
            )
            for i, (part, k) in enumerate(train_parts)
        ]
    )
    if len(train) < config.batch:
        raise ConfigError(f"{len(train)} training frames are fewer than one batch of {config.batch}")
    val = _Parts(
        [
            FrameDataset(
                part,
                TrainingTransform(
                    config.samplers,
                    k,
                    config.size,
                    multiple,
                    seed=_part_seed(VALIDATION_SEED, i),
                    augment=False,
                    prefill=prefill,
                ),
            )
            for i, (part, k) in enumerate(val_parts)
        ]
    )
    validation = [
        _collate([val[i] for i in range(j, min(j + config.batch, len(val)))])
        for j in range(0, len(val), config.batch)
    ]
    return _Data(train, validation, description)


def _part_seed(seed: int, part: int) -> int:
    """Distinct random streams for the parts (scales) of one seed, and for different seeds."""
    return seed * 16 + part


def _collate(items: list[dict]) -> dict:
    return torch.utils.data.default_collate(items)


def epoch_order(seed: int, epoch: int, count: int) -> np.ndarray:
    """The order of the ``count`` training frames in ``epoch``."""
    return np.random.default_rng(np.random.SeedSequence((seed, epoch, _ORDER_STREAM))).permutation(count)


def _ignore_sigint(_worker_id: int) -> None:
    # Ctrl-C reaches the whole process group; the training process alone handles it
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _batches(data: _Data, config: TrainConfig, start_step: int) -> Iterator[tuple[int, dict]]:
    """(epoch, batch) for every step from ``start_step`` on, forever."""
    count = len(data.train)
    per_epoch = count // config.batch
    epoch, position = divmod(start_step, per_epoch)
    while True:
        order = epoch_order(config.seed, epoch, count)
        batches = [
            order[j * config.batch : (j + 1) * config.batch].tolist() for j in range(position, per_epoch)
        ]
        data.train.set_epoch(epoch)  # the loader's workers copy the dataset when it starts
        loader = DataLoader(
            data.train,
            batch_sampler=batches,
            num_workers=config.workers,
            worker_init_fn=_ignore_sigint if config.workers else None,
            collate_fn=_collate,
        )
        for batch in loader:
            yield epoch, batch
        epoch, position = epoch + 1, 0


def validate(model: DepthCompletionNet, batches: list[dict], device: torch.device) -> tuple[float, float]:
    """Mean over frames of the MAE and RMSE (metres) on the pixels with a known truth."""
    model.eval()
    maes, rmses = [], []
    with torch.no_grad():
        for batch in batches:
            inputs = _inputs(batch, device)
            prediction = model(**inputs)
            gt = batch["gt"].to(device)
            for p, g in zip(prediction, gt):
                valid = g > 0
                error = (p - g)[valid]
                maes.append(float(error.abs().mean()))
                rmses.append(float(error.square().mean().sqrt()))
    model.train()
    return float(np.mean(maes)), float(np.mean(rmses))


def _inputs(batch: dict, device: torch.device) -> dict:
    return {
        name: batch[name].to(device).contiguous(memory_format=torch.channels_last)
        for name in ("rgb", "sparse", "prefill", "distance")
    }


# ----------------------------------------------------------------------------- the run
@dataclass
class _State:
    step: int = 0
    elapsed_s: float = 0.0
    best_val_mae: float = math.inf
    best_step: int | None = None
    history: list = field(default_factory=list)

    def to_dict(self) -> dict:
        data = asdict(self)
        data["best_val_mae"] = None if not math.isfinite(self.best_val_mae) else self.best_val_mae
        return data

    @classmethod
    def from_dict(cls, data: dict) -> _State:
        best = data.get("best_val_mae")
        return cls(
            int(data["step"]),
            float(data["elapsed_s"]),
            math.inf if best is None else float(best),
            data.get("best_step"),
            list(data.get("history", [])),
        )


class _Interrupt:
    """Turns the first Ctrl-C into a request to stop after the current step."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def __enter__(self):
        with contextlib.suppress(ValueError):  # not the main thread: no handler, Ctrl-C as usual
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        self.requested = True
        signal.signal(
            signal.SIGINT, self._previous or signal.default_int_handler
        )  # a second one stops at once

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        return False


def train(config: TrainConfig, *, on_step: Callable[[int, dict], None] | None = None) -> TrainResult:
    """Train (or resume training) into ``config.out``; see the module docstring.

    ``on_step(step, row)`` is called after every step (``row`` holds the step's loss, and the
    validation numbers on validation steps). Ctrl-C (SIGINT) stops after the current step,
    saves ``last.safetensors`` and raises :class:`KeyboardInterrupt`.
    """
    outputs = OutputSet()
    outputs.input(config.dataset_options.get("path"), "dataset path")
    folder = outputs.folder(config.out, "output folder", owner="train")
    if config.cache is not None:
        outputs.folder(config.cache, "scene cache folder", owner="scene cache")
    outputs.check()
    device = resolve_device(config.device)
    check_samplers(config.samplers)
    frames = None if config.dataset == "synthetic" else _open(config)  # bad options fail before any write
    with outputs.commit() as staged, exclusive(staged[folder], "training run"):
        return _run(config, staged[folder], device, on_step, frames)


def _run(config: TrainConfig, out: Path, device: torch.device, on_step, frames) -> TrainResult:
    started = time.time()
    if config.threads:
        torch.set_num_threads(config.threads)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        model = DepthCompletionNet(config.model)
    model.to(device, memory_format=torch.channels_last).train()
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    state = _State()
    if (out / LAST).is_file():
        state = _resume(out / LAST, config, model, optimizer, device)
    resumed_from = state.step
    files = {name: out / name for name in (LAST, BEST, "train.csv", "curves.png", "run.json")}
    if _finished(config, state):
        if (
            config.model.uncertainty
            and (out / BEST).is_file()
            and "intervals" not in read_checkpoint(out / BEST).metadata
        ):
            _calibrate_best(out / BEST, _build_data(config, model.multiple, frames).validation, device)
        return TrainResult(out, state.step, state.best_val_mae, state.best_step, resumed_from, files)
    data = _build_data(config, model.multiple, frames)
    run_info = _run_info(config, data, model, started)
    _write_json(out / "run.json", {**run_info, "status": "running", "resumed_from_step": resumed_from})
    training = {key: run_info[key] for key in ("command", "settings", "data", "versions", "machine")}
    total = config.steps
    bar = tqdm(
        total=total,
        initial=state.step if total else 0,
        desc="train",
        unit="step",
        disable=not config.progress,
        dynamic_ncols=True,
    )
    losses, interval_start, interval_samples = [], time.perf_counter(), 0
    step_clock = time.perf_counter()
    status = "finished"
    try:
        with _Interrupt() as interrupt:
            for epoch, batch in _batches(data, config, state.step):
                progress = state.step / total if total else state.elapsed_s / (60.0 * config.minutes)
                lr = learning_rate(config.learning_rate, progress)
                for group in optimizer.param_groups:
                    group["lr"] = lr
                inputs = _inputs(batch, device)
                with torch.autocast(device.type, dtype=torch.bfloat16, enabled=config.precision == "bf16"):
                    prediction, log_scale = model.distribution(**inputs)
                loss = training_loss(
                    prediction, log_scale, batch["gt"].to(device), inputs["sparse"], config.uncertainty_weight
                )
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                state.step += 1
                now = time.perf_counter()
                state.elapsed_s += now - step_clock
                step_clock = now
                losses.append(float(loss.detach()))
                interval_samples += int(batch["rgb"].shape[0])
                done = _finished(config, state)
                row = {"step": state.step, "epoch": epoch, "loss": losses[-1], "lr": lr}
                if state.step % config.log_every == 0 or done:
                    rate = interval_samples / max(now - interval_start, 1e-9)
                    row.update(loss=float(np.mean(losses)), samples_per_s=rate, elapsed_s=state.elapsed_s)
                    losses, interval_start, interval_samples = [], now, 0
                    bar.set_postfix(loss=f"{row['loss']:.4f}", samples_s=f"{rate:.1f}")
                if state.step % config.validate_every == 0 or done:
                    validation_start = time.perf_counter()
                    row["val_mae"], row["val_rmse"] = validate(model, data.validation, device)
                    if row["val_mae"] < state.best_val_mae:
                        state.best_val_mae, state.best_step = row["val_mae"], state.step
                        save_checkpoint(
                            out / BEST,
                            model,
                            training={
                                **training,
                                "step": state.step,
                                "val_mae": row["val_mae"],
                                "val_rmse": row["val_rmse"],
                            },
                        )
                    bar.set_postfix(loss=f"{row['loss']:.4f}", val_mae=f"{row['val_mae']:.4f}")
                    step_clock = time.perf_counter()  # validation is neither training time nor throughput
                    interval_start += step_clock - validation_start
                if "samples_per_s" in row or "val_mae" in row:
                    state.history.append(row)
                    _write_csv(out / "train.csv", state.history)
                bar.update(1 if total else 0)
                if on_step is not None:
                    on_step(state.step, row)
                if state.step % config.checkpoint_every == 0 or done or interrupt.requested:
                    _save_last(out / LAST, model, optimizer, state, config, training)
                if interrupt.requested:
                    status = "interrupted"
                    raise KeyboardInterrupt
                if done:
                    break
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    else:
        if config.model.uncertainty and (out / BEST).is_file():
            _calibrate_best(out / BEST, data.validation, device)
    finally:
        bar.close()
        if status == "interrupted" and (out / LAST).is_file():
            state = _State.from_dict(read_checkpoint(out / LAST).train_state)
        _write_curves(out / "curves.png", state.history)
        _write_json(
            out / "run.json",
            {
                **run_info,
                "status": status,
                "resumed_from_step": resumed_from,
                "steps_done": state.step,
                "train_seconds": state.elapsed_s,
                "wall_seconds_this_call": time.time() - started,
                "samples_per_s": _mean_rate(state.history),
                "best_val_mae": state.to_dict()["best_val_mae"],
                "best_step": state.best_step,
                "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            },
        )
    return TrainResult(out, state.step, state.best_val_mae, state.best_step, resumed_from, files)


def interval_quantiles(model: DepthCompletionNet, batches: list[dict], device: torch.device) -> dict:
    """The 68 % and 95 % quantiles of ``|log truth − log prediction| / b`` over the pixels with a
    known truth of ``batches`` (the validation inputs), and how many pixels they come from.

    For a Laplace error they would be ln(1/0.32) = 1.139 and ln 20 = 2.996; the real error is
    more peaked and heavier-tailed, and the quantiles measured on validation data make the
    predicted intervals cover what they claim (:func:`~geosparse.learn.inference.predict_distribution`).
    """
    model.eval()
    ratios = []
    with torch.no_grad():
        for batch in batches:
            depth, log_scale = model.distribution(**_inputs(batch, device))
            gt = batch["gt"].to(device)
            valid = gt > 0
            error = (torch.log(gt[valid]) - torch.log(depth[valid])).abs() * torch.exp(-log_scale[valid])
            ratios.append(error.cpu().numpy())
    model.train()
    ratios = np.concatenate(ratios)
    q68, q95 = np.quantile(ratios, [0.68, 0.95])
    return {"68": float(q68), "95": float(q95), "pixels": int(ratios.size)}


def _calibrate_best(path: Path, batches: list[dict], device: torch.device) -> None:
    """Write the validation quantiles of :func:`interval_quantiles` into the best checkpoint."""
    checkpoint = read_checkpoint(path)
    model = checkpoint.build_model(device, channels_last=True)
    intervals = {**interval_quantiles(model, batches, device), "fitted_on": "the run's validation inputs"}
    save_checkpoint(path, model, training=checkpoint.metadata.get("training"), intervals=intervals)


def _finished(config: TrainConfig, state: _State) -> bool:
    if config.steps is not None:
        return state.step >= config.steps
    return state.elapsed_s >= 60.0 * config.minutes


def _save_last(path: Path, model, optimizer, state: _State, config: TrainConfig, training: dict) -> None:
    save_checkpoint(
        path,
        model,
        optimizer=optimizer,
        training={**training, "step": state.step},
        train_state={**state.to_dict(), "settings": config.settings()},
    )


def _resume(path: Path, config: TrainConfig, model, optimizer, device) -> _State:
    checkpoint = read_checkpoint(path)
    train_state = checkpoint.train_state
    if train_state is None:
        raise ConfigError(f"{path} holds no training state; use another --out")
    stored, wanted = dict(train_state.get("settings", {})), config.settings()
    for settings in (stored, wanted):  # geometry:beta=1 is geometry: the default spelt out
        if isinstance(settings.get("samplers"), list):
            settings["samplers"] = [resolved_sampler_spec(s) for s in settings["samplers"]]
    if isinstance(stored.get("model"), dict):  # a run from before a model setting existed has its default
        with contextlib.suppress(ConfigError, TypeError):
            stored["model"] = ModelConfig.from_dict(stored["model"]).to_dict()
    changed = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
    if changed:
        details = "; ".join(f"{k}: was {stored.get(k)!r}, now {wanted.get(k)!r}" for k in changed[:4])
        raise ConfigError(
            f"{path.parent} holds a run with other settings ({details}); "
            "use another --out, or the original settings to resume"
        )
    model.load_state_dict(checkpoint.model_tensors)
    model.to(device, memory_format=torch.channels_last)
    groups = checkpoint.metadata.get("optimizer_param_groups")
    states: dict[int, dict] = {}
    for name, tensor in checkpoint.optimizer_tensors.items():
        index, _, key = name.partition(".")
        states.setdefault(int(index), {})[key] = tensor
    for group in groups:
        if "betas" in group:
            group["betas"] = tuple(group["betas"])
    optimizer.load_state_dict({"state": states, "param_groups": groups})
    return _State.from_dict(train_state)


def _run_info(config: TrainConfig, data: _Data, model, started: float) -> dict:
    return {
        "command": list(config.command) if config.command else sys.argv,
        "settings": config.settings(),
        "seed": config.seed,
        "data": data.description,
        "parameters": parameter_count(model),
        "versions": _versions(),
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "device": config.device,
        },
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(started)),
    }


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    found = {"python": platform.python_version()}
    for name in ("geosparse", "torch", "numpy", "safetensors"):
        with contextlib.suppress(PackageNotFoundError):
            found[name] = version(name)
    return found


def _mean_rate(history: list[dict]) -> float | None:
    rates = [row["samples_per_s"] for row in history if row.get("samples_per_s")]
    return float(np.median(rates)) if rates else None


def _write_json(path: Path, data: dict) -> None:
    with atomic_write(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=str) + "\n")


def _write_csv(path: Path, history: list[dict]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_FIELDS, extrasaction="ignore")
    writer.writeheader()
    for row in history:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in CSV_FIELDS})
    with atomic_write(path) as tmp:
        tmp.write_text(buffer.getvalue())


def _write_curves(path: Path, history: list[dict]) -> None:
    """Training loss and validation MAE against the step, as a PNG."""
    from ..viz import new_figure, save_figure

    fig = new_figure(10, 3.6)
    loss_ax, val_ax = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    rows = [r for r in history if "samples_per_s" in r]
    if rows:
        losses = [r["loss"] for r in rows]
        loss_ax.plot([r["step"] for r in rows], losses, color="tab:blue")
        if min(losses) > 0:  # the uncertainty's NLL term makes the loss negative once it is sure
            loss_ax.set_yscale("log")
    loss_ax.set(xlabel="step", ylabel="training loss (L1 / sparse median + w·NLL)", title="training loss")
    rows = [r for r in history if r.get("val_mae") is not None]
    if rows:
        steps = [r["step"] for r in rows]
        val_ax.plot(steps, [r["val_mae"] for r in rows], marker="o", label="MAE")
        val_ax.plot(steps, [r["val_rmse"] for r in rows], marker="s", label="RMSE")
        val_ax.legend()
    val_ax.set(xlabel="step", ylabel="metres", title="validation error")
    fig.tight_layout()
    save_figure(fig, path)
