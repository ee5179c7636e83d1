"""The data of a training run: the training frames, the validation batches, the batches of
every step (a pure function of the step), and the rendering of the synthetic scenes.

With ``minutes`` the rendering of the synthetic training scenes shares the run's time budget:
the validation scenes are all rendered first, then training scenes until
:data:`RENDER_SHARE` of the time left has passed (at least one batch of them); the run trains
on those, and the next run into the same cache renders more (:func:`render_scenes`).
"""

from __future__ import annotations

import signal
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
RENDER_SHARE = 0.4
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


def render_scenes(config: TrainConfig, deadline: float | None = None) -> int:
    """Render the synthetic scenes the run needs into its cache; the training scenes it may use.

    ``deadline`` (``time.monotonic()`` seconds): stop rendering training scenes then (keeping at
    least one batch), and say so in a warning; None renders all ``config.scenes``.
    """
    width, height = config.size
    caches = []
    for scale in config.scales:
        train = SceneCache(cache_root(config), TRAIN_SCENE_SEED, width * scale, height * scale)
        val = SceneCache(cache_root(config), VALIDATION_SCENE_SEED, width * scale, height * scale)
        if scale == config.scales[0]:
            check_held_out(train.scene_seeds(config.scenes))
        val.ensure(config.validation_scenes, config.progress, what="validation scenes")
        caches.append(train)
    least = min(config.scenes, config.batch)
    ready = config.scenes
    for cache in caches:
        ready = min(ready, cache.ensure(ready, config.progress, deadline=deadline, least=least))
    if ready < config.scenes:
        warnings.warn(
            f"rendered {ready} of the {config.scenes} training scenes within the time budget "
            "(--minutes); training on those, and the next run into the same cache renders more",
            stacklevel=2,
        )
    return ready


def cache_root(config: TrainConfig) -> Path:
    return Path(config.cache) if config.cache else Path(config.out) / "cache"


def _synthetic_parts(config: TrainConfig, scenes: int) -> tuple[list, list, dict]:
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
        val.append(
            (Concatenated([val_cache.frames(config.validation_scenes, p) for p in config.protocols]), k)
        )
        sizes.append(f"{width * scale}x{height * scale} (K {k[0]}-{k[1]} per {width}x{height} crop)")
    description = {
        "train": f"synthetic dataset seed {TRAIN_SCENE_SEED}, frames 0..{scenes - 1}, at " + ", ".join(sizes),
        "validation": f"synthetic dataset seed {VALIDATION_SCENE_SEED}, "
        f"frames 0..{config.validation_scenes - 1}",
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


def build_data(config: TrainConfig, multiple: int, frames, scenes: int | None = None) -> TrainData:
    """The run's data: ``frames`` of a dataset, or (synthetic) the first ``scenes`` cached
    training scenes (default ``config.scenes``; render them first, :func:`render_scenes`)."""
    if config.dataset == "synthetic":
        parts = _synthetic_parts(config, config.scenes if scenes is None else scenes)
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
