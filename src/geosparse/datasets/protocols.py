"""Evaluation protocols applied to frames on load, the Eigen crop, and lazy frame sequences.

- ``full``: the frame as stored.
- ``marigold-dc-nyu``: Marigold-DC's NYU protocol (docs/method.md, Data): resize to 320×240, centre crop
  to 304×228; intrinsics become fx·sx, fy·sy, cx·sx − 8, cy·sy − 6 (sx = 320/W, sy = 240/H;
  for 640×480 input exactly fx/2, fy/2, cx/2 − 8, cy/2 − 6, the ``nyu-crop`` preset). The RGB
  image is resized with an anti-aliased bilinear filter; depth, labels and masks with the
  nearest neighbour, so no depth is invented between a valid and a missing pixel. A frame
  with its own sparse points (``extra["sparse"]``) is refused: they cannot be resampled.
- Eigen crop: the evaluation mask rows 45..470, columns 41..600 of a 640×480 frame (the white
  border of the NYU labeled images lies outside), scaled proportionally for other sizes and
  carried through the protocol like the depth.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
from PIL import Image

from ..errors import ConfigError
from ..registry import Registry
from .registry import Frame

__all__ = [
    "PROTOCOLS",
    "apply_protocol",
    "eigen_crop_mask",
    "LazyFrames",
    "EIGEN_CROP_640x480",
]

#: (top, bottom, left, right) of the Eigen crop at 640×480, as numpy slice bounds.
EIGEN_CROP_640x480 = (45, 471, 41, 601)
MARIGOLD_RESIZE = (320, 240)
MARIGOLD_CROP = (304, 228)


def eigen_crop_mask(height: int, width: int) -> np.ndarray:
    """(H, W) bool, True inside the Eigen crop (scaled from 640×480 to this size)."""
    top, bottom, left, right = EIGEN_CROP_640x480
    sy, sx = height / 480.0, width / 640.0
    mask = np.zeros((height, width), dtype=bool)
    mask[round(top * sy) : round(bottom * sy), round(left * sx) : round(right * sx)] = True
    return mask


def _full(frame: Frame) -> Frame:
    return frame


def _marigold_dc_nyu(frame: Frame) -> Frame:
    if frame.extra.get("sparse") is not None:
        raise ConfigError(
            f"frame {frame.id!r} comes with its own sparse points, which the marigold-dc-nyu protocol "
            "cannot resize and crop without moving or losing some; use the protocol 'full' "
            "(Marigold-DC's processed folders are already at 304x228), or move the sparse/ folder away"
        )
    h, w = frame.depth.shape
    (rw, rh), (cw, ch) = MARIGOLD_RESIZE, MARIGOLD_CROP
    left, top = (rw - cw) // 2, (rh - ch) // 2
    intrinsics = frame.intrinsics.scaled(rw / w, rh / h, centre_aligned=False).cropped(left, top, cw, ch)

    def crop(a):
        return None if a is None else a[top : top + ch, left : left + cw]

    return replace(
        frame,
        rgb=crop(_resize_rgb(frame.rgb, rw, rh)),
        depth=crop(_resize_nearest(frame.depth, rw, rh)),
        gt=crop(_resize_nearest(frame.gt, rw, rh)),
        labels=crop(None if frame.labels is None else _resize_nearest(frame.labels, rw, rh)),
        eval_mask=crop(None if frame.eval_mask is None else _resize_nearest(frame.eval_mask, rw, rh)),
        intrinsics=intrinsics,
    )


def _resize_rgb(rgb: np.ndarray, width: int, height: int) -> np.ndarray:
    return np.asarray(Image.fromarray(rgb).resize((width, height), Image.Resampling.BILINEAR))


def _resize_nearest(array: np.ndarray, width: int, height: int) -> np.ndarray:
    """Nearest-neighbour resize sampling the source pixel under each target pixel's centre."""
    h, w = array.shape[:2]
    rows = np.minimum(((np.arange(height) + 0.5) * h / height).astype(np.int64), h - 1)
    cols = np.minimum(((np.arange(width) + 0.5) * w / width).astype(np.int64), w - 1)
    return np.ascontiguousarray(array[rows[:, None], cols[None, :]])


#: The protocols: functions ``(frame, **options) -> Frame`` by name, built-in ones, installed
#: packages' ``geosparse.protocols`` entry points and ``py:module:function``.
PROTOCOLS = Registry("protocol", group="geosparse.protocols", skip=1)
PROTOCOLS.register("full", _full)
PROTOCOLS.register("marigold-dc-nyu", _marigold_dc_nyu)


def apply_protocol(frame: Frame, protocol: str = "full", *, eigen_crop: bool = False) -> Frame:
    """The frame under ``protocol``; with ``eigen_crop`` its ``eval_mask`` is limited to the crop.

    The Eigen crop is defined on the stored frame, so it is applied before the protocol's
    resize and crop.
    """
    name, options = PROTOCOLS.check(protocol)
    if eigen_crop:
        crop = eigen_crop_mask(*frame.depth.shape)
        frame = replace(frame, eval_mask=crop if frame.eval_mask is None else frame.eval_mask & crop)
    return PROTOCOLS.member(name)(frame, **options)


class LazyFrames(Sequence):
    """A sequence of frames loaded one at a time by ``load(id) -> Frame``, with a protocol applied.

    Nothing is read until a frame is indexed; ``ids`` lists the frame ids in order.
    """

    def __init__(
        self,
        ids: Sequence[str],
        load: Callable[[str], Frame],
        protocol: str = "full",
        eigen_crop: bool = False,
    ):
        PROTOCOLS.check(protocol)
        if not ids:
            raise ConfigError("the dataset has no frames; check its path and layout")
        self.ids = list(ids)
        self._load = load
        self.protocol = protocol
        self.eigen_crop = bool(eigen_crop)

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        return apply_protocol(self._load(self.ids[index]), self.protocol, eigen_crop=self.eigen_crop)
