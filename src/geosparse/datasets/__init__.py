"""Datasets of RGB-D frames for sampling and evaluation.

Every dataset is a sequence of :class:`Frame` (``len(ds)``, ``ds[i]``, iteration), built by
name with :func:`open_dataset`. Readers register themselves with :func:`register_dataset`
(:mod:`~geosparse.datasets.registry`); the built-in ones do so on the import below.
"""

from . import kitti, marigold_folder, nyu, nyu_h5, rgbd_folder, synthetic_rooms, void  # noqa: F401
from .registry import (
    DATASETS,
    Frame,
    available_datasets,
    check_dataset_options,
    dataset_factory,
    open_dataset,
    register_dataset,
)

__all__ = [
    "DATASETS",
    "Frame",
    "register_dataset",
    "open_dataset",
    "dataset_factory",
    "check_dataset_options",
    "available_datasets",
]
