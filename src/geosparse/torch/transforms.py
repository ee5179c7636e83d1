"""Sparse depth as a data-loading transform, reproducible under multi-worker loading.

The random stream of a sample is ``numpy.random.SeedSequence((seed, epoch, index))``: it
depends on the transform's base seed, the epoch it was set to and the sample's index, not on
which DataLoader worker runs it or in which order, so a run repeats exactly with any
``num_workers``.

Fresh samples every epoch: call ``transform.set_epoch(epoch)`` (or ``set_epoch`` of the
:class:`~geosparse.torch.FrameDataset` holding it) before iterating the DataLoader for that
epoch. A DataLoader copies the dataset into new workers at the start of every epoch, so the
new epoch reaches them; with ``persistent_workers=True`` the workers keep the copy they
started with and every epoch repeats the first one's samples.
"""

from __future__ import annotations

import inspect
from typing import Any

import numpy as np
import torch

from ..errors import ConfigError, ShapeMismatchError, UnknownNameError
from ..geometry import reliability
from ..intrinsics import Intrinsics
from ..limits import check_count, check_seed_value, count_range
from ..options import parse_spec
from ..samplers import DEFAULT_SAMPLER, available_samplers, sample
from ._workers import check_numba_in_worker

__all__ = ["SparseDepthTransform"]

#: sampler options that also shape the reliability score (β, neighbourhood, optional terms)
_RELIABILITY_OPTIONS = frozenset(inspect.signature(reliability).parameters) - {
    "depth",
    "intrinsics",
    "labels",
}


class SparseDepthTransform:
    """Add sparse depth drawn by a geosparse sampler to a sample dict.

    Parameters
    ----------
    k : pixels per sample, or ``(low, high)``: a K drawn uniformly from low..high
        (inclusive) for every sample, for training with varying density. With the ``given``
        sampler, K of the sample's own points (``given:all=true``: all of them, K unused).
    sampler : a registered sampler name or spec (``"geometry"``, ``"uniform"``,
        ``"geometry:beta=4"``); ``sampler_options`` are merged over the spec's. Default
        :data:`~geosparse.samplers.DEFAULT_SAMPLER` (``"poisson-disk:weight=geometry"``), as
        everywhere; ``"geometry"`` is the paper's sampler.
    seed : base seed of the random streams.
    with_reliability : also add ``reliability``, :func:`geosparse.reliability` of the depth
        with those sampler options it takes (``beta``, ``window``, the optional terms...);
        for the ``geometry`` sampler exactly the weights it drew with.
    with_mask : also add ``mask``, True at the drawn pixels.

    A sample is a dict with ``index`` (int, the sample's position in its dataset: it seeds
    the draw), ``depth`` ((H, W) array or (1, H, W) / (H, W) tensor, metres), ``intrinsics``
    (:class:`~geosparse.Intrinsics` or ``fx, fy, cx, cy``) and optionally ``rgb`` ((H, W, 3)
    uint8 array or (3, H, W) tensor, float in [0, 1] or uint8), ``labels`` ((H, W)) and
    ``given`` (the frame's own sparse points, laid out like ``depth``, 0 = no point: what the
    ``given`` sampler draws from; :class:`~geosparse.torch.FrameDataset` adds it for frames
    that have them). The returned dict is a copy with ``sparse`` (and ``reliability``, ``mask``) added in the
    type and layout of ``depth``; nothing else changes.

    Examples
    --------
    >>> import numpy as np
    >>> from geosparse import Intrinsics
    >>> from geosparse.torch import SparseDepthTransform
    >>> wall = np.full((24, 32), 2.0, np.float32)
    >>> item = {"index": 0, "depth": wall, "intrinsics": Intrinsics(30, 30, 16, 12)}
    >>> out = SparseDepthTransform(k=50, sampler="geometry", with_mask=True)(item)
    >>> int((out["sparse"] > 0).sum()), int(out["mask"].sum()), float(out["sparse"].max())
    (50, 50, 2.0)
    >>> same = SparseDepthTransform(k=50, sampler="geometry")(item)  # the index seeds the draw
    >>> bool((same["sparse"] == out["sparse"]).all())
    True
    """

    def __init__(
        self,
        k: int | tuple[int, int],
        sampler: str = DEFAULT_SAMPLER,
        *,
        seed: int = 0,
        with_reliability: bool = False,
        with_mask: bool = False,
        **sampler_options: Any,
    ) -> None:
        self.k_range = _check_k(k)
        name, spec_options = parse_spec(sampler)
        if name not in available_samplers():
            choices = ", ".join(available_samplers())
            raise UnknownNameError(f"unknown sampler {name!r}; choose one of {choices}")
        self.sampler = name
        self.options = {**spec_options, **sampler_options}
        self.seed = _check_seed(seed, "seed")
        self.epoch = 0
        self.with_reliability = bool(with_reliability)
        self.with_mask = bool(with_mask)

    def set_epoch(self, epoch: int) -> None:
        """Draw the samples of ``epoch`` from now on (see the module notes on workers)."""
        self.epoch = _check_seed(epoch, "epoch")

    def rng(self, index: int) -> np.random.Generator:
        """The random stream of sample ``index`` in the current epoch."""
        entropy = (self.seed, self.epoch, _check_seed(index, "index"))
        return np.random.default_rng(np.random.SeedSequence(entropy))

    def __call__(self, item: dict) -> dict:
        if "index" not in item:
            raise ConfigError(
                "SparseDepthTransform needs the sample's 'index' in the dict (it seeds the draw); "
                "wrap the frames in geosparse.torch.FrameDataset, or add 'index' yourself"
            )
        check_numba_in_worker()
        depth = _as_numpy_depth(item["depth"])
        intr = _as_intrinsics(item.get("intrinsics"))
        labels = None if item.get("labels") is None else _as_numpy(item["labels"])
        rng = self.rng(int(item["index"]))
        low, high = self.k_range
        k = int(rng.integers(low, high, endpoint=True))
        drawn = sample(
            depth,
            k,
            sampler=self.sampler,
            intrinsics=intr,
            rng=rng,
            rgb=None if item.get("rgb") is None else _as_numpy_rgb(item["rgb"]),
            labels=labels,
            given=None if item.get("given") is None else _as_numpy_depth(item["given"], "given"),
            **self.options,
        )
        out = dict(item)
        out["sparse"] = _like(drawn.depth, item["depth"])
        if self.with_mask:
            out["mask"] = _like(drawn.mask, item["depth"])
        if self.with_reliability:
            if self.sampler == "geometry":
                score = drawn.weights
            else:
                options = {key: value for key, value in self.options.items() if key in _RELIABILITY_OPTIONS}
                score = reliability(depth, intr, labels=labels, **options)
            out["reliability"] = _like(score, item["depth"])
        return out

    def __repr__(self) -> str:
        low, high = self.k_range
        k = low if low == high else (low, high)
        return (
            f"SparseDepthTransform(k={k!r}, sampler={self.sampler!r}, seed={self.seed}, "
            f"epoch={self.epoch}, options={self.options})"
        )


def _check_k(k) -> tuple[int, int]:
    low, high = (k, k) if np.ndim(k) == 0 else tuple(k) if len(k) == 2 else (None, None)
    try:
        low, high = check_count(low, "k"), check_count(high, "k")
    except ConfigError:
        raise ConfigError(f"k must be {count_range()} or a (low, high) pair of them, got {k!r}") from None
    if low > high:
        raise ConfigError(f"k range ({low}, {high}) is empty; give low <= high")
    return int(low), int(high)


def _check_seed(value, what: str) -> int:
    return check_seed_value(value, what)


def _as_numpy(value) -> np.ndarray:
    return value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else np.asarray(value)


def _as_numpy_depth(depth, what: str = "depth") -> np.ndarray:
    """(H, W) array of a depth map given as (H, W) or (1, H, W)."""
    arr = _as_numpy(depth)
    if arr.ndim == 3 and arr.shape[0] == 1:
        arr = arr[0]
    if arr.ndim != 2:
        raise ShapeMismatchError(f"{what} must be (H, W) or (1, H, W), got shape {arr.shape}")
    return arr


def _as_numpy_rgb(rgb) -> np.ndarray:
    """(H, W, 3) uint8 of an (H, W, 3) array or a (3, H, W) tensor (float [0, 1] or uint8)."""
    if not isinstance(rgb, torch.Tensor):
        return np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[0] != 3:
        raise ShapeMismatchError(f"an rgb tensor must be (3, H, W), got shape {tuple(rgb.shape)}")
    image = rgb.detach().cpu().permute(1, 2, 0)
    if image.is_floating_point():
        image = (image.clamp(0, 1) * 255).round()
    return image.to(torch.uint8).numpy()


def _as_intrinsics(value) -> Intrinsics | None:
    if value is None or isinstance(value, (Intrinsics, str)):
        return value
    values = _as_numpy(value).astype(np.float64).ravel()
    if values.shape != (4,):
        raise ShapeMismatchError(f"intrinsics must be fx, fy, cx, cy, got {values.size} values")
    return Intrinsics(*values.tolist())


def _like(array: np.ndarray, reference):
    """``array`` (H, W) in the type and layout of the sample's ``reference`` depth."""
    if isinstance(reference, torch.Tensor):
        return torch.from_numpy(np.ascontiguousarray(array)).reshape(reference.shape)
    return array.reshape(np.shape(reference))
