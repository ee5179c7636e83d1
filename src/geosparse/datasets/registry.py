"""What a dataset is, a sequence of :class:`Frame`, and how one is found by name.

Readers register a factory with :func:`register_dataset`; :func:`open_dataset` builds one by name.
The built-in readers register when :mod:`geosparse.datasets` is imported.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import UnknownNameError
from ..intrinsics import Intrinsics

__all__ = ["Frame", "register_dataset", "open_dataset", "dataset_factory", "available_datasets"]


@dataclass
class Frame:
    """One RGB-D frame.

    Attributes
    ----------
    id : unique name of the frame within its dataset.
    rgb : (H, W, 3) uint8.
    depth : (H, W) float32 metres, 0 = missing: the depth to sample from.
    gt : (H, W) float32 metres, 0 = missing: the depth to evaluate against (often ``depth``).
    intrinsics : :class:`Intrinsics` of this (possibly resized/cropped) frame.
    labels : optional (H, W) int semantic labels (0 = unlabelled).
    eval_mask : optional (H, W) bool, pixels that count in the metrics (e.g. the Eigen crop).
    extra : anything else a dataset provides (e.g. true normals of a synthetic scene).
    """

    id: str
    rgb: np.ndarray
    depth: np.ndarray
    gt: np.ndarray
    intrinsics: Intrinsics
    labels: np.ndarray | None = None
    eval_mask: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


_DATASETS: dict[str, Callable[..., Sequence[Frame]]] = {}


def register_dataset(name: str):
    """Decorator registering a dataset factory ``factory(**options) -> Sequence[Frame]``."""

    def decorate(factory):
        _DATASETS[name] = factory
        return factory

    return decorate


def available_datasets() -> list[str]:
    return sorted(_DATASETS)


def dataset_factory(name: str) -> Callable[..., Sequence[Frame]]:
    """The reader registered as ``name``."""
    if name not in _DATASETS:
        raise UnknownNameError(f"unknown dataset {name!r}; choose one of {', '.join(sorted(_DATASETS))}")
    return _DATASETS[name]


def open_dataset(name: str, **options) -> Sequence[Frame]:
    """Open the dataset registered as ``name`` with reader-specific options."""
    return dataset_factory(name)(**options)
