"""Completing one frame with a trained :class:`~geosparse.learn.model.DepthCompletionNet`.

Scale-aware inference
---------------------
The network learns what rooms look like at the pixel scale it was trained at: 160×120 crops of
rooms rendered at 160×120 and 320×240. A 640×480 frame shows the same surfaces two to four
times larger in pixels, and the network, run there, mistakes them for other structures. So a
frame is completed at a *working resolution* near :data:`WORKING_PIXELS`: it is reduced by the
integer factor ``F`` of :func:`working_downscale` (the image by averaging F×F blocks, each
sparse point moved to its block, several points of one block averaged), completed there, and
brought back to full size by bilinear interpolation of log depth; then each sparse point's own
value is restored, with a correction that fades over a few pixels
(:func:`restore_sparse_values`).

Bounded output
--------------
The prediction never leaves ``[min(sparse) / OUTPUT_MARGIN, max(sparse) × OUTPUT_MARGIN]``
(:data:`OUTPUT_MARGIN` = 1.5): the sparse points are the only metric evidence the network has,
and a room seldom extends half as far again beyond its farthest sampled point. The pixels that
the bound changes are counted in :attr:`Prediction.bounded`. A non-finite network output is an
error, never a result.

Uncertainty
-----------
A model with an uncertainty branch predicts the Laplace scale ``b`` of the log-depth error at
every pixel. The central 68 % and 95 % intervals of log depth have the half-widths ``q68·b``
and ``q95·b``, with the quantiles of ``|error| / b`` measured on the training run's validation
inputs (the checkpoint's ``intervals``; for a Laplace error they would be ln(1/0.32) and
ln 20, the values used when a checkpoint has none). In metres :class:`Prediction` gives the
symmetric half-widths ``depth · sinh(q68·b)`` and ``depth · sinh(q95·b)``.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from scipy import ndimage

from ..errors import BackendOutputError, InvalidDepthError
from ..limits import check_count
from ..validation import as_depth, as_rgb
from .inputs import frame_inputs, pad_frame
from .model import DepthCompletionNet

__all__ = [
    "predict",
    "predict_distribution",
    "Prediction",
    "torch_threads",
    "working_downscale",
    "downscale_frame",
    "restore_sparse_values",
    "input_warnings",
    "WORKING_PIXELS",
    "OUTPUT_MARGIN",
]

#: The frame area (pixels) the network is run at: that of the 320×240 training rooms.
WORKING_PIXELS = 320 * 240
#: How far (as a factor) a prediction may lie beyond the nearest and the farthest sparse value.
OUTPUT_MARGIN = 1.5
#: Log-depth half-widths of the Laplace 68 % and 95 % central intervals, per unit of b.
LAPLACE_68, LAPLACE_95 = math.log(1.0 / 0.32), math.log(20.0)
#: What the network was trained on, for :func:`input_warnings`.
TRAINED_DENSITY = (100 / (320 * 240) / 4, 500 / (160 * 120))
MAX_TRAINED_POINTS, MIN_SIDE, MAX_SIDE = 2000, 96, 2000
#: Density (points per working pixel) above which the input is warned about as far outside training.
MAX_DENSITY = 0.05


@dataclass(frozen=True)
class Prediction:
    """A completed frame.

    depth : (H, W) float32 metres. half_width_68, half_width_95 : (H, W) float32 metres, the
        half-widths of the central 68 % / 95 % predictive intervals (None for a model without
        uncertainty). bounded : pixels that the output bound changed. downscale : the factor F
        the frame was completed at (1 = full size).
    """

    depth: np.ndarray
    half_width_68: np.ndarray | None
    half_width_95: np.ndarray | None
    bounded: int
    downscale: int


@contextlib.contextmanager
def torch_threads(count: int) -> Iterator[None]:
    """Run the block with ``count`` torch CPU threads, then restore the previous number."""
    previous = torch.get_num_threads()
    if count != previous:
        torch.set_num_threads(count)
    try:
        yield
    finally:
        if count != previous:
            torch.set_num_threads(previous)


def working_downscale(height: int, width: int) -> int:
    """The integer factor F ≥ 1 that brings an (H, W) frame nearest to :data:`WORKING_PIXELS`.

    >>> working_downscale(480, 640), working_downscale(228, 304), working_downscale(960, 1280)
    (2, 1, 4)
    """
    return max(1, round(math.sqrt(height * width / WORKING_PIXELS)))


def downscale_frame(rgb: np.ndarray, sparse: np.ndarray, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """The frame reduced by ``factor``: (⌈H/F⌉, ⌈W/F⌉, 3) uint8 and (⌈H/F⌉, ⌈W/F⌉) metres.

    The image is padded at the right and bottom by edge replication and averaged over F×F
    blocks; the sparse value of a block is the mean of the sparse points inside it (0 = none).
    """
    if factor == 1:
        return rgb, sparse
    padded_rgb, padded_sparse = pad_frame(rgb, sparse, factor)
    h, w = padded_sparse.shape[0] // factor, padded_sparse.shape[1] // factor
    blocks = padded_rgb.reshape(h, factor, w, factor, 3).astype(np.float32).mean(axis=(1, 3))
    small_rgb = np.clip(np.rint(blocks), 0, 255).astype(np.uint8)
    cells = padded_sparse.reshape(h, factor, w, factor)
    counts = (cells > 0).sum(axis=(1, 3))
    sums = cells.sum(axis=(1, 3), dtype=np.float64)
    small_sparse = np.where(counts > 0, sums / np.maximum(counts, 1), 0.0).astype(np.float32)
    return small_rgb, small_sparse


def restore_sparse_values(log_depth: np.ndarray, sparse: np.ndarray, radius: float) -> np.ndarray:
    """Log depth that equals ``log(sparse)`` at every sparse point, corrected nearby.

    log_depth : (H, W) float32 log metres. sparse : (H, W) float32 metres, 0 = no point.
    The correction at a pixel is the log-error at its nearest sparse point times
    ``exp(−d² / (2·radius²))``, d the distance in pixels to that point.
    """
    distance, (rows, cols) = ndimage.distance_transform_edt(sparse <= 0, return_indices=True)
    points = sparse > 0
    error = np.zeros_like(log_depth)
    error[points] = np.log(sparse[points]) - log_depth[points]
    weight = np.exp(-0.5 * (distance / radius) ** 2).astype(np.float32)
    return log_depth + error[rows, cols] * weight


def input_warnings(height: int, width: int, points: int, factor: int) -> list[str]:
    """Why an (H, W) frame with ``points`` sparse points lies far outside the model's training."""
    found = []
    if min(height, width) < MIN_SIDE or max(height, width) > MAX_SIDE:
        found.append(
            f"learned: a {width}x{height} frame is outside the {MIN_SIDE}-{MAX_SIDE} px per side the model "
            "was made for; expect larger errors"
        )
    density = points / (math.ceil(height / factor) * math.ceil(width / factor))
    if points > MAX_TRAINED_POINTS or density > MAX_DENSITY:
        low, high = TRAINED_DENSITY
        found.append(
            f"learned: {points} sparse points ({100 * density:.1f} % of the pixels at the working "
            "resolution) "
            f"lie far outside the {100 * low:.2f}-{100 * high:.1f} % the model was trained on; a dense or "
            "raw "
            "depth map is better filled by the 'linear' backend"
        )
    return found


def predict_distribution(
    model: DepthCompletionNet,
    rgb: np.ndarray,
    sparse: np.ndarray,
    device="cpu",
    *,
    downscale: int | None = None,
    intervals: dict | None = None,
) -> Prediction:
    """Dense depth of one frame, bounded, with its uncertainty where the model has one.

    Parameters
    ----------
    model : the network, in eval mode, on ``device``.
    rgb : (H, W, 3) uint8. sparse : (H, W) float32 metres, 0 = no sample, at least one sample.
    downscale : the working factor F; None = :func:`working_downscale`.
    intervals : ``{"68": q68, "95": q95}``, the quantiles of ``|log error| / b`` (a checkpoint's
        ``metadata["intervals"]``); None = those of a Laplace error.

    Warns (``UserWarning``) when the frame or its points lie far outside what the model was
    trained on (:func:`input_warnings`). Raises :class:`~geosparse.errors.InvalidDepthError`
    for a sparse map that is not float metres, holds NaN/inf or has no point.
    """
    sparse = as_depth(sparse, name="sparse depth")
    rgb = as_rgb(rgb, sparse)
    if not (sparse > 0).any():
        raise InvalidDepthError("sparse depth has no point to complete from; sample at least one pixel")
    height, width = sparse.shape
    # a factor beyond the frame's longer side would pad it to that size: refused, not allocated
    factor = (
        working_downscale(height, width)
        if downscale is None
        else check_count(downscale, f"downscale of a {width}x{height} frame", 1, max(height, width))
    )
    values = sparse[sparse > 0]
    for message in input_warnings(height, width, int(values.size), factor):
        warnings.warn(message, UserWarning, stacklevel=2)
    small_rgb, small_sparse = downscale_frame(rgb, sparse, factor)
    depth, log_scale = _network(model, small_rgb, small_sparse, device)
    log_depth = np.log(depth)
    if factor > 1:
        log_depth = _upsample(log_depth, factor, height, width)
        log_scale = None if log_scale is None else _upsample(log_scale, factor, height, width)
    log_depth = restore_sparse_values(log_depth, sparse, radius=float(factor))
    low, high = math.log(float(values.min()) / OUTPUT_MARGIN), math.log(float(values.max()) * OUTPUT_MARGIN)
    outside = (log_depth < low) | (log_depth > high)
    dense = np.exp(np.clip(log_depth, low, high)).astype(np.float32)
    half_68 = half_95 = None
    if log_scale is not None:
        scale = np.exp(log_scale)
        q68, q95 = (
            (LAPLACE_68, LAPLACE_95)
            if intervals is None
            else (float(intervals["68"]), float(intervals["95"]))
        )
        half_68 = (dense * np.sinh(q68 * scale)).astype(np.float32)
        half_95 = (dense * np.sinh(q95 * scale)).astype(np.float32)
    return Prediction(dense, half_68, half_95, int(outside.sum()), factor)


def predict(
    model: DepthCompletionNet,
    rgb: np.ndarray,
    sparse: np.ndarray,
    device="cpu",
    *,
    downscale: int | None = None,
) -> np.ndarray:
    """(H, W) float32 metres: the depth of :func:`predict_distribution`."""
    return predict_distribution(model, rgb, sparse, device, downscale=downscale).depth


def _network(
    model: DepthCompletionNet, rgb: np.ndarray, sparse: np.ndarray, device
) -> tuple[np.ndarray, np.ndarray | None]:
    """The network's depth (metres) and log Laplace scale (or None) at the frame's own size.

    The frame is padded right and bottom to the network's multiple and the outputs cut back;
    the inputs are channels-last (10–25 % faster on CPU with a channels-last model).
    """
    height, width = sparse.shape
    padded_rgb, padded_sparse = pad_frame(rgb, sparse, model.multiple)
    inputs = {
        name: tensor[None].to(device).contiguous(memory_format=torch.channels_last)
        for name, tensor in frame_inputs(padded_rgb, padded_sparse, model.config.prefill).items()
    }
    with torch.no_grad():
        depth, log_scale = model.distribution(**inputs)
    depth = depth[0, 0, :height, :width].float().cpu().numpy()
    if not np.isfinite(depth).all() or (depth <= 0).any():
        raise BackendOutputError(
            "the learned model produced non-finite or non-positive depth; its weights are unusable "
            "(retrain it, or use the shipped model)"
        )
    if log_scale is not None:
        log_scale = log_scale[0, 0, :height, :width].float().cpu().numpy()
    return depth.astype(np.float32), log_scale


def _upsample(values: np.ndarray, factor: int, height: int, width: int) -> np.ndarray:
    """(h, w) → (H, W) by bilinear interpolation at the centres of the full-size pixels."""
    tensor = torch.from_numpy(np.ascontiguousarray(values, dtype=np.float32))[None, None]
    up = F.interpolate(tensor, scale_factor=factor, mode="bilinear", align_corners=False)
    return up[0, 0, :height, :width].numpy()
