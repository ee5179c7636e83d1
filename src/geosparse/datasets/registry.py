"""What a dataset is, a sequence of :class:`Frame`, and how one is found by name.

Readers register a factory with :func:`register_dataset`; :func:`open_dataset` builds one by name
(or from outside: ``py:module:reader``, an installed ``geosparse.datasets`` entry point).
The built-in readers register when :mod:`geosparse.datasets` is imported.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from ..errors import ShapeMismatchError
from ..intrinsics import Intrinsics
from ..registry import Registry

#: A registered factory, returned as it is by the decorator.
F = TypeVar("F", bound=Callable)

__all__ = [
    "DATASETS",
    "Frame",
    "register_dataset",
    "open_dataset",
    "dataset_factory",
    "check_dataset_options",
    "available_datasets",
]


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

    def __post_init__(self) -> None:
        """Refuse arrays of different sizes here, at the frame's own sizes and naming it, rather
        than later at a padded or cropped size that the reader never had."""
        size = np.shape(self.depth)[:2]
        arrays = {"rgb": self.rgb, "gt": self.gt, "labels": self.labels, "eval_mask": self.eval_mask}
        arrays["extra['sparse']"] = self.extra.get("sparse") if isinstance(self.extra, dict) else None
        for name, array in arrays.items():
            if array is not None and np.shape(array)[:2] != size:
                h, w = size
                oh, ow = np.shape(array)[:2] if np.ndim(array) >= 2 else (None, None)
                raise ShapeMismatchError(
                    f"frame {self.id!r}: its {name} is {ow}x{oh} but its depth is {w}x{h}; every array "
                    "of a frame must have the depth's size (check the dataset's files)"
                )


#: The dataset readers: built-in ones, installed packages' ``geosparse.datasets`` entry points,
#: and ``py:module:reader`` (:class:`~geosparse.registry.Registry`).
DATASETS = Registry("dataset", group="geosparse.datasets")


def register_dataset(name: str) -> Callable[[F], F]:
    """Decorator registering a dataset factory ``factory(**options) -> Sequence[Frame]``; its
    annotated parameters are the reader's options, checked like every other registry's."""
    return DATASETS.register(name)


def available_datasets() -> list[str]:
    """Names of the dataset readers, with the installed plugins' (none imported)."""
    return DATASETS.names()


def dataset_factory(name: str) -> Callable[..., Sequence[Frame]]:
    """The reader registered as ``name`` (``py:module:reader`` imports it)."""
    return DATASETS.member(name).factory


def check_dataset_options(name: str, options: dict) -> dict:
    """``options`` checked against the declaration of the reader ``name``, nothing opened.

    Raises :class:`~geosparse.errors.UnknownNameError`, :class:`~geosparse.errors.PluginError`
    or :class:`~geosparse.errors.ConfigError` (an option the reader does not take, a value that
    does not fit)."""
    return DATASETS.check(name, **options)[1]


def open_dataset(name: str, **options: Any) -> Sequence[Frame]:
    """Open the dataset registered as ``name`` with reader-specific options, checked first
    (:func:`check_dataset_options`).

    Examples
    --------
    >>> from geosparse.datasets import open_dataset
    >>> rooms = open_dataset("synthetic", frames=2, width=32, height=24)  # generated, with true depth
    >>> frame = rooms[0]
    >>> len(rooms), frame.id, frame.depth.shape, frame.rgb.shape
    (2, 'synthetic-0-0000', (24, 32), (24, 32, 3))
    """
    return DATASETS.build(name, **options)
