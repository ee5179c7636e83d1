"""Any geosparse dataset (a sequence of :class:`~geosparse.datasets.Frame`) as a torch Dataset."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from ..datasets import Frame

__all__ = ["FrameDataset", "frame_to_tensors"]


def frame_to_tensors(frame: Frame, index: int) -> dict:
    """The tensors of one frame, in the usual layouts.

    Returns a dict with ``index`` (int), ``id`` (str), ``rgb`` (3, H, W) float32 in [0, 1],
    ``depth`` and ``gt`` (1, H, W) float32 metres (0 = missing), ``intrinsics`` (4,) float64
    ``fx, fy, cx, cy``, and where the frame has them ``labels`` (H, W) int64,
    ``eval_mask`` (1, H, W) bool and ``given`` (1, H, W) float32 metres, the frame's own sparse
    points (``frame.extra["sparse"]``, 0 = no point; the ``given`` sampler draws from them).
    """
    intr = frame.intrinsics
    item = {
        "index": index,
        "id": frame.id,
        "rgb": torch.from_numpy(np.ascontiguousarray(frame.rgb.transpose(2, 0, 1))).float().div_(255.0),
        "depth": torch.from_numpy(np.asarray(frame.depth, dtype=np.float32).copy())[None],
        "gt": torch.from_numpy(np.asarray(frame.gt, dtype=np.float32).copy())[None],
        "intrinsics": torch.tensor([intr.fx, intr.fy, intr.cx, intr.cy], dtype=torch.float64),
    }
    if frame.labels is not None:
        item["labels"] = torch.from_numpy(np.asarray(frame.labels, dtype=np.int64).copy())
    if frame.eval_mask is not None:
        item["eval_mask"] = torch.from_numpy(np.asarray(frame.eval_mask, dtype=bool).copy())[None]
    if frame.extra.get("sparse") is not None:
        item["given"] = torch.from_numpy(np.asarray(frame.extra["sparse"], dtype=np.float32).copy())[None]
    return item


class FrameDataset(Dataset):
    """A :class:`torch.utils.data.Dataset` over a geosparse dataset.

    Parameters
    ----------
    frames : any sequence of :class:`~geosparse.datasets.Frame` (what
        :func:`geosparse.datasets.open_dataset` returns).
    transform : optional callable on the item dict of :func:`frame_to_tensors`, e.g. a
        :class:`~geosparse.torch.SparseDepthTransform`.
    """

    def __init__(self, frames: Sequence[Frame], transform: Callable[[dict], dict] | None = None):
        self.frames = frames
        self.transform = transform

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> dict:
        if not 0 <= index < len(self.frames):
            raise IndexError(f"index {index} out of range for a dataset of {len(self.frames)} frames")
        item = frame_to_tensors(self.frames[index], int(index))
        return item if self.transform is None else self.transform(item)

    def set_epoch(self, epoch: int) -> None:
        """Pass the epoch to the transform (fresh sparse samples every epoch)."""
        if hasattr(self.transform, "set_epoch"):
            self.transform.set_epoch(epoch)
