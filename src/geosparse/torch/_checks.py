"""Input checks of the batched torch functions: depth batches and per-sample intrinsics."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from ..errors import IntrinsicsError, InvalidDepthError, ShapeMismatchError
from ..geometry import NormalOptions, check_window_fits
from ..intrinsics import Intrinsics

__all__ = ["as_depth_batch", "intrinsics_batch", "BatchIntrinsics"]

#: The intrinsics of a batch: one :class:`Intrinsics` for all, one per sample, or a (B, 4) tensor
#: ``fx, fy, cx, cy`` (pixels).
BatchIntrinsics = Intrinsics | Sequence[Intrinsics] | torch.Tensor


def as_depth_batch(depth, *, allow_nonfinite: bool = False) -> torch.Tensor:
    """Return ``depth`` as a float32 (B, H, W) tensor in metres on its own device, checked.

    0 marks "no measurement"; negative values raise :class:`InvalidDepthError`, and so do
    NaN/inf unless ``allow_nonfinite`` is set (they then become 0 in the returned copy).
    """
    if not isinstance(depth, torch.Tensor):
        raise InvalidDepthError(
            f"depth must be a torch.Tensor of shape (B, H, W), got {type(depth).__name__}; "
            "use torch.as_tensor(array)[None] for a single NumPy depth map"
        )
    if depth.ndim != 3:
        raise InvalidDepthError(
            f"depth must have shape (B, H, W), got {tuple(depth.shape)}; "
            "use depth[None] for one map, depth[:, 0] for (B, 1, H, W)"
        )
    if not depth.is_floating_point():
        raise InvalidDepthError(f"depth must be float metres, got dtype {depth.dtype}")
    if depth.numel() == 0:
        raise InvalidDepthError(f"depth is empty (shape {tuple(depth.shape)})")
    depth = depth.to(torch.float32)
    finite = torch.isfinite(depth)
    if not allow_nonfinite and not bool(finite.all()):
        raise InvalidDepthError(
            f"depth has {int((~finite).sum())} NaN/inf values; mark missing depth with 0, "
            "or pass allow_nonfinite=True to treat them as missing"
        )
    depth = torch.where(finite, depth, torch.zeros((), dtype=depth.dtype, device=depth.device))
    negative = depth < 0
    if bool(negative.any()):
        raise InvalidDepthError(
            f"depth has {int(negative.sum())} negative values (min {float(depth.min()):.4g} m); "
            "depth must be >= 0 metres, with 0 for missing"
        )
    return depth


def intrinsics_batch(intrinsics: BatchIntrinsics, depth: torch.Tensor) -> torch.Tensor:
    """Per-sample intrinsics as a float64 (B, 4) tensor ``fx, fy, cx, cy`` on depth's device.

    ``intrinsics`` is one :class:`~geosparse.Intrinsics` (shared by the batch), a sequence of
    B of them (or of specs :meth:`Intrinsics.parse` takes), or a (B, 4) / (4,) tensor or
    array of ``fx, fy, cx, cy`` in pixels.
    """
    batch, height, width = depth.shape
    if isinstance(intrinsics, (Intrinsics, str)):
        intrinsics = [intrinsics] * batch
    if isinstance(intrinsics, Sequence) and not isinstance(intrinsics, str):
        if len(intrinsics) != batch:
            raise ShapeMismatchError(f"got {len(intrinsics)} intrinsics for a batch of {batch} depth maps")
        parsed = [Intrinsics.parse(item) for item in intrinsics]
        for item in parsed:
            item.check_image((height, width))
        table = torch.tensor([[i.fx, i.fy, i.cx, i.cy] for i in parsed], dtype=torch.float64)
    else:
        table = torch.as_tensor(intrinsics).to(torch.float64)
        if table.shape == (4,):
            table = table.expand(batch, 4)
        if table.shape != (batch, 4):
            raise ShapeMismatchError(
                f"intrinsics tensor must have shape ({batch}, 4) (fx, fy, cx, cy per sample), "
                f"got {tuple(table.shape)}"
            )
        if not bool(torch.isfinite(table).all()):
            raise IntrinsicsError("intrinsics contain NaN/inf; give finite pixel values")
        if not bool((table[:, :2] > 0).all()):
            raise IntrinsicsError("focal lengths fx, fy must be positive pixels")
    return table.to(depth.device)


def check_window(window: int, min_points: int, shape: tuple[int, ...]) -> None:
    """The NumPy path's rules for the window size (for images of ``shape``, (..., H, W)) and
    the minimum neighbour count."""
    NormalOptions(window=window, min_points=min_points)
    check_window_fits(window, shape)
