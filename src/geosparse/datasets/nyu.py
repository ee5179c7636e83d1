"""``nyu``: the labeled NYU Depth v2 file ``nyu_depth_v2_labeled.mat`` (docs/method.md, Data).

The file is MATLAB v7.3, i.e. HDF5; h5py sees every array transposed: ``images`` is
(1449, 3, 640, 480) and ``depths``/``rawDepths``/``labels`` (1449, 640, 480). Frames are read
one at a time (nothing is loaded up front) and come out as RGB (480, 640, 3) uint8, depth
(480, 640) float32 metres and labels (480, 640) uint16 (0 = unlabelled), with the colour
camera's intrinsics (the ``nyu`` preset).

Splits are the official ones (``splits.mat``), embedded in the package as 1-based indices:
``test`` (654 frames), ``train`` (795) and ``all`` (1449). Frame ids are the 1-based index,
zero-padded to four digits (``"0001"``).
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import ConfigError, DepthFileError
from ..intrinsics import Intrinsics
from .protocols import LazyFrames
from .registry import Frame, register_dataset

__all__ = ["open_nyu", "split_indices", "NYU_FRAMES", "DEPTH_SOURCES"]

NYU_FRAMES = 1449
#: Depth arrays of the labeled file: in-painted (dense, the paper's setting) and raw (holes = 0).
DEPTH_SOURCES = ("depths", "rawDepths")
SPLITS = ("test", "train", "all")


def split_indices(split: str) -> list[int]:
    """The 1-based frame indices of an official split (``test``, ``train`` or ``all``)."""
    if split not in SPLITS:
        raise ConfigError(f"unknown NYU split {split!r}; choose one of {', '.join(SPLITS)}")
    if split == "all":
        return list(range(1, NYU_FRAMES + 1))
    text = resources.files("geosparse").joinpath(f"data/nyu_{split}_indices_1based.json").read_text()
    return [int(i) for i in json.loads(text)["indices"]]


@register_dataset("nyu")
def open_nyu(
    path,
    split: str = "test",
    depth: str = "depths",
    gt: str = "depths",
    protocol: str = "full",
    eigen_crop: bool = False,
) -> LazyFrames:
    """Frames of ``nyu_depth_v2_labeled.mat``.

    Parameters
    ----------
    path : the labeled ``.mat`` file.
    split : ``test`` (official 654), ``train`` (795) or ``all``.
    depth : array to sample from, ``depths`` (in-painted) or ``rawDepths``.
    gt : array to evaluate against, ``depths`` or ``rawDepths``.
    protocol, eigen_crop : see :mod:`geosparse.datasets.protocols`.
    """
    for what, value in (("depth", depth), ("gt", gt)):
        if value not in DEPTH_SOURCES:
            raise ConfigError(f"NYU {what}={value!r}; choose one of {', '.join(DEPTH_SOURCES)}")
    reader = _LabeledFile(Path(path))
    indices = split_indices(split)
    if max(indices) > reader.count:
        raise DepthFileError(f"{path} holds {reader.count} frames, fewer than the {split} split needs")
    by_id = {f"{i:04d}": i for i in indices}

    def load(frame_id: str) -> Frame:
        return reader.frame(frame_id, by_id[frame_id] - 1, depth, gt)

    return LazyFrames(list(by_id), load, protocol, eigen_crop)


class _LabeledFile:
    """The open HDF5 file; opened on first use and kept open."""

    def __init__(self, path: Path):
        if not path.is_file():
            raise DepthFileError(f"NYU labeled file {path} does not exist (nyu_depth_v2_labeled.mat)")
        self.path = path
        self._file = None
        images = self._h5()["images"]
        if images.ndim != 4 or images.shape[1] != 3:
            raise DepthFileError(f"{path}: 'images' has shape {images.shape}, expected (N, 3, W, H)")
        self.count = images.shape[0]

    def _h5(self):
        if self._file is None:
            import h5py

            try:
                self._file = h5py.File(self.path, "r")
            except OSError as exc:
                raise DepthFileError(f"cannot open {self.path} as HDF5 (MATLAB v7.3): {exc}") from None
            missing = [n for n in ("images", *DEPTH_SOURCES) if n not in self._file]
            if missing:
                raise DepthFileError(f"{self.path} lacks the datasets {missing}; is it the labeled NYU file?")
        return self._file

    def frame(self, frame_id: str, index: int, depth_name: str, gt_name: str) -> Frame:
        h5 = self._h5()
        rgb = np.ascontiguousarray(h5["images"][index].transpose(2, 1, 0))
        depth = _depth(h5, depth_name, index)
        gt = depth if gt_name == depth_name else _depth(h5, gt_name, index)
        labels = np.ascontiguousarray(h5["labels"][index].T) if "labels" in h5 else None
        h, w = depth.shape
        return Frame(
            frame_id,
            rgb,
            depth,
            gt,
            Intrinsics.preset("nyu").with_size(w, h),
            labels=labels,
            extra={"nyu_index_1based": index + 1},
        )


def _depth(h5, name: str, index: int) -> np.ndarray:
    return np.ascontiguousarray(h5[name][index].T, dtype=np.float32)
