"""Training data of the learned backend: cached synthetic scenes and the training transform.

Scene seeds
-----------
The ``synthetic`` dataset builds frame i of dataset seed s from the scene seed
``SeedSequence([s, i])``. Training uses dataset seed :data:`TRAIN_SCENE_SEED` (1), validation
:data:`VALIDATION_SCENE_SEED` (2); dataset seed 0 — the default of ``geosparse evaluate
--dataset synthetic``, of ``geosparse demo`` and of the studies — is never trained or
validated on. :func:`check_held_out` also checks that no training scene seed equals one of
the held-out scene seeds.

Rendering a room costs ≈ 0.1–0.5 s, far more than a training step's share, so each scene
is rendered once (with its simulated Kinect depth) into ``<cache>/<name>/<index>.npz`` and
read from there; an interrupted rendering resumes with the missing files.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from ..datasets import Frame, open_dataset
from ..errors import ConfigError, Remedy, ShapeMismatchError
from ..intrinsics import Intrinsics
from ..io import atomic_write
from ..samplers import check_sampler_spec, sample
from ..torch import SparseDepthTransform
from .augment import colour_dropout, photometric
from .inputs import padded_size, prefill_and_distance

__all__ = [
    "TRAIN_SCENE_SEED",
    "VALIDATION_SCENE_SEED",
    "HELD_OUT_SCENE_SEEDS",
    "SceneCache",
    "CachedFrames",
    "SampleFrom",
    "TrainingTransform",
    "check_held_out",
    "check_samplers",
]

TRAIN_SCENE_SEED = 1
VALIDATION_SCENE_SEED = 2
#: Dataset seeds whose scenes training never sees: the default test scenes, and validation.
HELD_OUT_SCENE_SEEDS = (0, VALIDATION_SCENE_SEED)
#: Frames per held-out dataset seed checked against the training scenes.
HELD_OUT_CHECKED_FRAMES = 1000
PROTOCOLS = ("gt", "sensor")
#: Stream ids that keep the transform's random choices apart from the sparse draw's stream.
_CHOICE_STREAM = 7


class SceneCache:
    """Synthetic scenes of one dataset seed and size, rendered once into ``root``.

    Each file holds the image, the true depth, the simulated Kinect depth, the labels and
    the intrinsics of one frame of ``open_dataset("synthetic", seed=seed, ...)``.
    """

    def __init__(self, root, seed: int, width: int, height: int):
        self.seed, self.width, self.height = int(seed), int(width), int(height)
        self.folder = Path(root) / f"synthetic-seed{self.seed}-{self.width}x{self.height}"

    def _dataset(self, count: int):
        return open_dataset(
            "synthetic",
            frames=max(int(count), 1),
            seed=self.seed,
            protocol="sensor",
            width=self.width,
            height=self.height,
        )

    def path(self, index: int) -> Path:
        return self.folder / f"{index:05d}.npz"

    def ensure(
        self,
        count: int,
        progress: bool = True,
        *,
        what: str = "training scenes",
        deadline: float | None = None,
        least: int = 1,
    ) -> int:
        """Render the scenes 0..count-1 that are not in the cache yet; how many are there.

        ``deadline`` (``time.monotonic()`` seconds): stop rendering then, once the first
        ``least`` scenes are there; the return value is the number of scenes 0..n-1 all cached.
        """
        dataset = self._dataset(count)
        self._check_description(dataset)
        missing = [i for i in range(count) if not self.path(i).is_file()]
        desc = f"render {what} ({self.width}x{self.height})"
        with tqdm(missing, desc=desc, unit="scene", disable=not progress, dynamic_ncols=True) as bar:
            for index in bar:
                if deadline is not None and index >= least and time.monotonic() >= deadline:
                    return index
                self._render(dataset, index)
        return count

    def _render(self, dataset, index: int) -> None:
        frame = dataset[index]
        intr = frame.intrinsics
        with atomic_write(self.path(index), suffix=".npz") as tmp, open(tmp, "wb") as fh:
            np.savez(
                fh,
                rgb=frame.rgb,
                gt=frame.gt,
                raw=frame.extra["raw"],
                labels=frame.labels.astype(np.uint8),
                intrinsics=np.array([intr.fx, intr.fy, intr.cx, intr.cy]),
                id=np.array(frame.id),
                scene_seed=np.array(frame.extra["scene_seed"], dtype=np.int64),
            )

    def _check_description(self, dataset) -> None:
        """Refuse a cache folder rendered with another sensor model (the scenes would differ)."""
        description = {
            "dataset": "synthetic",
            "seed": self.seed,
            "width": self.width,
            "height": self.height,
            "sensor": asdict(dataset.sensor),
        }
        path = self.folder / "cache.json"
        text = json.dumps(description, indent=2, sort_keys=True) + "\n"
        if path.is_file():
            if json.loads(path.read_text()) != json.loads(text):
                raise ConfigError(
                    f"scene cache {self.folder} was rendered with other settings; delete it or "
                    "use another cache folder"
                )
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        with atomic_write(path) as tmp:
            tmp.write_text(text)

    def scene_seeds(self, count: int) -> list[int]:
        dataset = self._dataset(count)
        return [dataset.scene_seed(i) for i in range(count)]

    def frames(self, count: int, protocol: str) -> CachedFrames:
        """The first ``count`` cached scenes as frames under ``protocol`` (gt or sensor)."""
        return CachedFrames(self.folder, count, protocol)


class CachedFrames(Sequence):
    """Frames read from a :class:`SceneCache` folder; under ``sensor`` the depth to sample
    from is the simulated Kinect depth, under ``gt`` the true depth (the truth is ``gt``)."""

    def __init__(self, folder, count: int, protocol: str):
        if protocol not in PROTOCOLS:
            raise ConfigError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
        self.folder, self.count, self.protocol = Path(folder), int(count), protocol

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, index: int) -> Frame:
        if not 0 <= index < self.count:
            raise IndexError(f"frame {index} out of range for {self.count} cached scenes")
        with np.load(self.folder / f"{index:05d}.npz") as data:
            gt = data["gt"]
            fx, fy, cx, cy = data["intrinsics"].tolist()
            h, w = gt.shape
            return Frame(
                id=str(data["id"]),
                rgb=data["rgb"],
                depth=data["raw"] if self.protocol == "sensor" else gt,
                gt=gt,
                intrinsics=Intrinsics(fx, fy, cx, cy, w, h),
                labels=data["labels"].astype(np.int64),
                extra={"protocol": self.protocol, "scene_seed": int(data["scene_seed"])},
            )


class SampleFrom(Sequence):
    """Frames of any dataset, the sparse input drawn from their ``depth`` (``sensor``: what the
    sensor measured) or from their ``gt`` (``gt``)."""

    def __init__(self, frames: Sequence[Frame], protocol: str):
        if protocol not in PROTOCOLS:
            raise ConfigError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
        self.frames, self.protocol = frames, protocol

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> Frame:
        frame = self.frames[index]
        return replace(frame, depth=frame.gt) if self.protocol == "gt" else frame


class Concatenated(Sequence):
    """Several frame sequences one after the other."""

    def __init__(self, parts: Sequence[Sequence[Frame]]):
        self.parts = list(parts)
        self.offsets = np.cumsum([0] + [len(p) for p in self.parts])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getitem__(self, index: int) -> Frame:
        if not 0 <= index < len(self):
            raise IndexError(f"frame {index} out of range for {len(self)} frames")
        part = int(np.searchsorted(self.offsets, index, side="right")) - 1
        return self.parts[part][index - int(self.offsets[part])]


def check_held_out(train_scene_seeds: Sequence[int]) -> None:
    """Raise :class:`ConfigError` if a training scene is one of the held-out scenes."""
    held_out = set()
    for seed in HELD_OUT_SCENE_SEEDS:
        dataset = open_dataset("synthetic", frames=HELD_OUT_CHECKED_FRAMES, seed=seed)
        held_out.update(dataset.scene_seed(i) for i in range(HELD_OUT_CHECKED_FRAMES))
    shared = held_out.intersection(train_scene_seeds)
    if shared:
        raise ConfigError(f"training scenes {sorted(shared)[:5]} are also held-out test or validation scenes")


def check_samplers(specs: Sequence[str]) -> None:
    """Raise the sampler's own error for a spec with an unknown name or option, or a value
    that does not fit it (:func:`~geosparse.samplers.check_sampler_spec`), then for options
    that do not go together, by drawing a few pixels of a small tilted plane with it (the
    plane is also the ``given`` points, so that sampler draws too)."""
    for spec in specs:
        check_sampler_spec(spec)
    size = 32
    intr = Intrinsics(30.0, 30.0, (size - 1) / 2, (size - 1) / 2, size, size)
    u = (np.arange(size) - intr.cx) / intr.fx
    depth = (2.0 / (1.0 + 0.3 * u[None, :] + 0.1 * u[:, None])).astype(np.float32)
    rgb = np.zeros((size, size, 3), dtype=np.uint8)
    for spec in specs:
        SparseDepthTransform(1, spec)
        sample(
            depth,
            4,
            sampler=spec,
            intrinsics=intr,
            rng=np.random.default_rng(0),
            rgb=rgb,
            given=depth,
            allow_fewer=True,
        )


class TrainingTransform:
    """From a :class:`~geosparse.torch.FrameDataset` item to the network's inputs and target.

    Per sample (seeded by the base seed, the epoch and the sample's index, so any number of
    DataLoader workers gives the same batches): a random crop to ``size`` when the frame is
    larger (the centre with ``augment=False``), one of ``samplers`` chosen uniformly, K drawn
    uniformly in ``k`` by :class:`~geosparse.torch.SparseDepthTransform`; with ``augment`` a
    horizontal flip (p = 0.5) and, with ``photometric`` (the default), the camera effects of
    :func:`~geosparse.learn.augment.photometric` and the colour dropout of
    :func:`~geosparse.learn.augment.colour_dropout`; without it, a mild colour jitter
    (brightness ×U(0.8, 1.2), contrast ×U(0.8, 1.2), per-channel gain ×U(0.9, 1.1)); padding to
    ``multiple``; the ``prefill`` fill (``nearest`` or ``linear``) and the distance. The target ``gt`` is 0
    in the padding and
    wherever it is unknown.
    """

    def __init__(
        self,
        samplers: Sequence[str],
        k,
        size: tuple[int, int],
        multiple: int,
        *,
        seed: int = 0,
        augment: bool = True,
        photometric: bool = True,
        prefill: str = "nearest",
    ):
        if not samplers:
            raise ConfigError("give at least one sampler")
        self.samplers = [SparseDepthTransform(k, spec, seed=seed, allow_fewer=True) for spec in samplers]
        self.specs = list(samplers)
        self.size = (int(size[0]), int(size[1]))
        self.multiple = int(multiple)
        self.seed = int(seed)
        self.epoch = 0
        self.augment = bool(augment)
        self.photometric = bool(photometric)
        self.prefill = str(prefill)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)
        for transform in self.samplers:
            transform.set_epoch(epoch)

    def __call__(self, item: dict) -> dict:
        index = int(item["index"])
        rng = np.random.default_rng(np.random.SeedSequence((self.seed, self.epoch, index, _CHOICE_STREAM)))
        item = self._crop(item, rng)
        choice = int(rng.integers(len(self.samplers)))
        item = self.samplers[choice](item)
        rgb, sparse, gt = item["rgb"], item["sparse"], item["gt"]
        if self.augment:
            if rng.random() < 0.5:
                rgb, sparse, gt = rgb.flip(-1), sparse.flip(-1), gt.flip(-1)
            rgb = colour_dropout(photometric(rgb, rng), rng) if self.photometric else _jitter(rgb, rng)
        h, w = sparse.shape[-2:]
        ph, pw = padded_size(h, w, self.multiple)
        rgb = torch.nn.functional.pad(rgb[None], (0, pw - w, 0, ph - h), mode="replicate")[0]
        sparse = torch.nn.functional.pad(sparse, (0, pw - w, 0, ph - h))
        gt = torch.nn.functional.pad(gt, (0, pw - w, 0, ph - h))
        if not bool((sparse > 0).any()):
            raise ShapeMismatchError(f"frame {item['id']} gave no sparse sample; it has no valid depth")
        prefill, distance = prefill_and_distance(sparse[0].numpy(), self.prefill)
        return {
            "index": index,
            "id": item["id"],
            "sampler": choice,
            "k": int((sparse > 0).sum()),
            "rgb": rgb.contiguous(),
            "sparse": sparse.contiguous(),
            "prefill": torch.from_numpy(prefill)[None],
            "distance": torch.from_numpy(distance)[None],
            "gt": gt.contiguous(),
        }

    def _crop(self, item: dict, rng: np.random.Generator) -> dict:
        width, height = self.size
        h, w = item["depth"].shape[-2:]
        if (h, w) == (height, width):
            return item
        if h < height or w < width:
            raise ShapeMismatchError(
                f"frame {item['id']} is {w}x{h}, smaller than the training size {width}x{height}; "
                "give a smaller size",
                remedies=(Remedy("give a smaller size", "size", "give a smaller {flag}"),),
            )
        top = int(rng.integers(h - height + 1)) if self.augment else (h - height) // 2
        left = int(rng.integers(w - width + 1)) if self.augment else (w - width) // 2
        out = dict(item)
        for name in ("rgb", "depth", "gt", "labels", "eval_mask"):
            if name in item:
                out[name] = item[name][..., top : top + height, left : left + width]
        intrinsics = item["intrinsics"].clone()
        intrinsics[2] -= left
        intrinsics[3] -= top
        out["intrinsics"] = intrinsics
        return out


def _jitter(rgb: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """Brightness, contrast and per-channel gain of a (3, H, W) image in [0, 1]."""
    brightness, contrast = rng.uniform(0.8, 1.2), rng.uniform(0.8, 1.2)
    gain = torch.from_numpy(rng.uniform(0.9, 1.1, size=3).astype(np.float32)).view(3, 1, 1)
    mean = rgb.mean()
    return ((rgb - mean) * float(contrast) + mean).mul(float(brightness) * gain).clamp(0.0, 1.0)
