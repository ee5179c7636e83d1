"""Batched reliability score ``cos^β θ`` in torch (docs/method.md, The sampler)."""

from __future__ import annotations

import torch

from ..errors import ConfigError
from ..geometry import DEFAULT_BETA, DEFAULT_NORMALS, Beta
from ..options import check_value
from ._checks import BatchIntrinsics
from .normals import BatchNormals, estimate_normals

__all__ = ["reliability", "angle_score"]


def angle_score(normals: BatchNormals, beta: float = DEFAULT_BETA) -> torch.Tensor:
    """(B, H, W) float32 ``cos^β θ`` in [0, 1]; 0 where there is no normal."""
    return torch.pow(normals.view_cosine(), check_value(beta, Beta, "beta"))


def reliability(
    depth: torch.Tensor,
    intrinsics: BatchIntrinsics | None = None,
    *,
    beta: float = DEFAULT_BETA,
    window: int = DEFAULT_NORMALS.window,
    min_points: int = DEFAULT_NORMALS.min_points,
) -> torch.Tensor:
    """The paper's reliability score of every pixel of a batch, as :func:`geosparse.reliability`.

    Parameters
    ----------
    depth : (B, H, W) float tensor, metres (0 = missing), or precomputed
        :class:`BatchNormals` (then ``intrinsics``, ``window`` and ``min_points`` are unused).
    intrinsics : one :class:`~geosparse.Intrinsics`, a list of B, or a (B, 4) tensor
        ``fx, fy, cx, cy``; needed with a depth batch.
    beta : exponent β ≥ 1.

    Returns
    -------
    (B, H, W) float32 in [0, 1] on the device of ``depth``, 0 where no normal exists.
    """
    if isinstance(depth, BatchNormals):
        normals = depth
    else:
        if intrinsics is None:
            raise ConfigError("reliability() of a depth batch needs the camera intrinsics")
        normals = estimate_normals(depth, intrinsics, window=window, min_points=min_points)
    return angle_score(normals, beta)
