"""The network's inputs from one frame: pre-fill, distance, padding, tensors.

Frames whose sides are not multiples of the network's :attr:`~DepthCompletionNet.multiple`
are padded on the right and bottom (the image by edge replication, the sparse map with
"no sample") and the prediction is cut back to the frame, so no pixel of the frame is lost.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy import ndimage

from ..fill import linear_fill

__all__ = ["nearest_prefill", "prefill_and_distance", "padded_size", "pad_frame", "frame_inputs"]


def nearest_prefill(sparse: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depth of the nearest sample and the distance to it, for every pixel.

    Parameters
    ----------
    sparse : (H, W) float32 metres, 0 = no sample; at least one sample.

    Returns
    -------
    prefill : (H, W) float32 metres. distance : (H, W) float32 pixels (Euclidean, 0 at samples).
    """
    distance, (rows, cols) = ndimage.distance_transform_edt(sparse <= 0, return_indices=True)
    return sparse[rows, cols].astype(np.float32), distance.astype(np.float32)


def prefill_and_distance(sparse: np.ndarray, prefill: str) -> tuple[np.ndarray, np.ndarray]:
    """The ``prefill`` fill (``nearest`` or ``linear``, :mod:`geosparse.fill`) of an (H, W)
    sparse map in metres and the distance in pixels to the nearest sample, both (H, W) float32."""
    nearest, distance = nearest_prefill(sparse)
    if prefill == "nearest":
        return nearest, distance
    return linear_fill(sparse, nearest), distance


def padded_size(height: int, width: int, multiple: int) -> tuple[int, int]:
    """The smallest (H', W') >= (H, W) with both sides multiples of ``multiple``."""
    return -(-height // multiple) * multiple, -(-width // multiple) * multiple


def pad_frame(rgb: np.ndarray, sparse: np.ndarray, multiple: int) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 and (H, W) metres padded right and bottom to multiples of ``multiple``.

    The image repeats its edge pixels; the sparse map gets no samples in the padding.
    """
    h, w = sparse.shape
    ph, pw = padded_size(h, w, multiple)
    if (ph, pw) == (h, w):
        return rgb, sparse
    rgb = np.pad(rgb, ((0, ph - h), (0, pw - w), (0, 0)), mode="edge")
    sparse = np.pad(sparse, ((0, ph - h), (0, pw - w)))
    return rgb, sparse


def frame_inputs(rgb: np.ndarray, sparse: np.ndarray, prefill: str = "nearest") -> dict[str, torch.Tensor]:
    """The network's inputs of one (already padded) frame, without the batch axis.

    ``rgb`` (H, W, 3) uint8, ``sparse`` (H, W) float32 metres → ``rgb`` (3, H, W) in [0, 1],
    ``sparse``, ``prefill`` (metres, by the ``prefill`` rule) and ``distance`` (pixels), each
    (1, H, W) float32.
    """
    prefill, distance = prefill_and_distance(sparse, prefill)
    return {
        "rgb": torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1))).float().div_(255.0),
        "sparse": torch.from_numpy(np.ascontiguousarray(sparse, dtype=np.float32))[None],
        "prefill": torch.from_numpy(prefill)[None],
        "distance": torch.from_numpy(distance)[None],
    }
