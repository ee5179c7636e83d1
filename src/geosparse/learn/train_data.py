"""The data of a training run: the training frames, the validation batches, the batches of
every step (a pure function of the step), and the rendering of the synthetic scenes.

With ``minutes`` the rendering of the synthetic training scenes shares the run's time budget:
the validation scenes are all rendered first, then training scenes until
:data:`RENDER_SHARE` of the time left has passed (at least one batch of them); the run trains
on those, and the next run into the same cache renders more (:func:`render_scenes`).
"""

from __future__ import annotations

import signal
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from ..datasets import open_dataset
from ..errors import ConfigError, Remedy
from ..threads import ThreadPlan, apply_threads
from ..torch import FrameDataset
from .data import (
    TRAIN_SCENE_SEED,
    VALIDATION_SCENE_SEED,
    Concatenated,
    SampleFrom,
    SceneCache,
    TrainingTransform,
    check_held_out,
)
from .train_config import TrainConfig

__all__ = [
    "TrainData",
    "build_data",
    "open_frames",
    "render_scenes",
    "scale_k_range",
    "epoch_order",
    "step_batches",
    "model_inputs",
    "RENDER_SHARE",
]

#: Seed of the validation samples: the same inputs for every training seed, so runs compare.
VALIDATION_SEED = 0
#: Share of a ``minutes`` run's time left that rendering training scenes may take.
RENDER_SHARE = 0.25
_ORDER_STREAM = 11


@dataclass
class TrainData:
    """The training frames (one part per scale), the validation batches and a description."""

    train: Parts
    validation: list[dict]
    description: dict


class Parts(torch.utils.data.Dataset):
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


def open_frames(config: TrainConfig) -> Sequence:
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


def render_scenes(config: TrainConfig, deadline: float | None = None) -> tuple[int, int]:
    """Render the synthetic scenes the run needs into its cache; how many training and
    validation scenes it may use.

    ``deadline`` (``time.monotonic()`` seconds): stop rendering then (keeping at least one batch
    of validation and of training scenes), and say so in a warning; None renders them all.
    """
    width, height = config.size
    sizes = [(width * scale, height * scale) for scale in config.scales]
    train = [SceneCache(cache_root(config), TRAIN_SCENE_SEED, w, h) for w, h in sizes]
    val = [SceneCache(cache_root(config), VALIDATION_SCENE_SEED, w, h) for w, h in sizes]
    check_held_out(train[0].scene_seeds(config.scenes))
    # the validation scenes may take half of the rendering's time: the rest is for training scenes
    val_deadline = None if deadline is None else time.monotonic() + (deadline - time.monotonic()) / 2
    n_val = _render(val, config.validation_scenes, config, val_deadline, "validation scenes")
    n_train = _render(train, config.scenes, config, deadline, "training scenes")
    if (n_train, n_val) != (config.scenes, config.validation_scenes):
        warnings.warn(
            f"rendered {n_train} of the {config.scenes} training scenes and {n_val} of the "
            f"{config.validation_scenes} validation scenes within the time budget (--minutes); "
            "the run uses those, and the next run into the same cache renders more",
            stacklevel=2,
        )
    return n_train, n_val


def _render(caches: list[SceneCache], count: int, config: TrainConfig, deadline, what: str) -> int:
    """The scenes 0..n-1 rendered into every cache by ``deadline`` (at least one batch)."""
    least = min(count, config.batch)
    for cache in caches:
        count = min(count, cache.ensure(count, config.progress, what=what, deadline=deadline, least=least))
    return count


def cache_root(config: TrainConfig) -> Path:
    return Path(config.cache) if config.cache else Path(config.out) / "cache"


def _synthetic_parts(config: TrainConfig, scenes: int, n_val: int) -> tuple[list, list, dict]:
    if config.dataset_options:
        raise ConfigError(
            f"the synthetic training data takes no dataset options, got {config.dataset_options}"
        )
    width, height = config.size
    train, val, sizes = [], [], []
    for scale in config.scales:
        k = scale_k_range(config.k, scale)
        train_cache = SceneCache(cache_root(config), TRAIN_SCENE_SEED, width * scale, height * scale)
        val_cache = SceneCache(cache_root(config), VALIDATION_SCENE_SEED, width * scale, height * scale)
        train.append((Concatenated([train_cache.frames(scenes, p) for p in config.protocols]), k))
        val.append((Concatenated([val_cache.frames(n_val, p) for p in config.protocols]), k))
        sizes.append(f"{width * scale}x{height * scale} (K {k[0]}-{k[1]} per {width}x{height} crop)")
    description = {
        "train": f"synthetic dataset seed {TRAIN_SCENE_SEED}, frames 0..{scenes - 1}, at " + ", ".join(sizes),
        "validation": f"synthetic dataset seed {VALIDATION_SCENE_SEED}, frames 0..{n_val - 1}",
    }
    return train, val, description


def _dataset_parts(config: TrainConfig, frames) -> tuple[list, list, dict]:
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


def build_data(
    config: TrainConfig, multiple: int, frames, scenes: tuple[int, int] | None = None
) -> TrainData:
    """The run's data: ``frames`` of a dataset, or (synthetic) the first (training, validation)
    ``scenes`` cached (default all of them; render them first, :func:`render_scenes`)."""
    if config.dataset == "synthetic":
        n_train, n_val = (config.scenes, config.validation_scenes) if scenes is None else scenes
        parts = _synthetic_parts(config, n_train, n_val)
    else:
        parts = _dataset_parts(config, frames)
    train_parts, val_parts, description = parts
    train = Parts(
        [_frame_dataset(config, part, k, multiple, i, True) for i, (part, k) in enumerate(train_parts)]
    )
    if len(train) < config.batch:
        raise ConfigError(f"{len(train)} training frames are fewer than one batch of {config.batch}")
    val = Parts(
        [_frame_dataset(config, part, k, multiple, i, False) for i, (part, k) in enumerate(val_parts)]
    )
    validation = [
        collate([val[i] for i in range(j, min(j + config.batch, len(val)))])
        for j in range(0, len(val), config.batch)
    ]
    return TrainData(train, validation, description)


def _frame_dataset(config: TrainConfig, part, k, multiple: int, index: int, training: bool) -> FrameDataset:
    seed = part_seed(config.seed if training else VALIDATION_SEED, index)
    transform = TrainingTransform(
        config.samplers,
        k,
        config.size,
        multiple,
        seed=seed,
        augment=config.augment and training,
        photometric=config.photometric,
        prefill=config.model.prefill,
    )
    return FrameDataset(part, transform)


def part_seed(seed: int, part: int) -> int:
    """Distinct random streams for the parts (scales) of one seed, and for different seeds."""
    return seed * 16 + part


def collate(items: list[dict]) -> dict:
    return torch.utils.data.default_collate(items)


def epoch_order(seed: int, epoch: int, count: int) -> np.ndarray:
    """The order of the ``count`` training frames in ``epoch``."""
    return np.random.default_rng(np.random.SeedSequence((seed, epoch, _ORDER_STREAM))).permutation(count)


class _WorkerInit:
    """A DataLoader worker's set-up: its thread counts, and Ctrl-C left to the training process
    (it reaches the whole process group)."""

    def __init__(self, plan: ThreadPlan):
        self.plan = plan

    def __call__(self, _worker_id: int) -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        apply_threads(self.plan, in_worker=True)


def step_batches(
    data: TrainData, config: TrainConfig, start_step: int, plan: ThreadPlan
) -> Iterator[tuple[int, dict]]:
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
            worker_init_fn=_WorkerInit(plan) if config.workers else None,
            collate_fn=collate,
        )
        for batch in loader:
            yield epoch, batch
        epoch, position = epoch + 1, 0


def model_inputs(batch: dict, device: torch.device) -> dict:
    """The network's inputs of a batch, on ``device`` in channels-last layout."""
    return {
        name: batch[name].to(device).contiguous(memory_format=torch.channels_last)
        for name in ("rgb", "sparse", "prefill", "distance")
    }
