"""Batched sparse-depth draws in torch (METHOD §2, steps 5–6).

Every sample of a batch gets exactly K distinct pixels, drawn without replacement with
probability ∝ its weights (successive draws) by the Efraimidis–Spirakis keys
``log E − log w`` with E ~ Exp(1): the K smallest keys (``topk``) are distributed exactly as
K successive weighted draws, in draw order. Weight 0 is never drawn.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..errors import ConfigError, NotEnoughPixelsError, UnknownNameError
from ..normals import DEFAULT_NORMALS
from ..reliability import DEFAULT_BETA
from ._checks import as_depth_batch
from .normals import estimate_normals
from .reliability import angle_score

__all__ = ["BatchSample", "sample", "weighted_without_replacement", "SAMPLERS"]

#: Samplers of the batched path: the paper's ``geometry`` sampler and the ``uniform`` baseline.
SAMPLERS = ("geometry", "uniform")


@dataclass(frozen=True)
class BatchSample:
    """The sparse depth drawn from a batch of dense maps.

    Attributes
    ----------
    depth : (B, H, W) float32 metres: the input depth at the K drawn pixels, 0 elsewhere.
    indices : (B, K) int64 flat pixel indices (row·W + col) in draw order.
    weights : (B, H, W) float32 per-pixel scores the sampler used, or None (uniform).
    sampler : the sampler's name.
    """

    depth: torch.Tensor
    indices: torch.Tensor
    weights: torch.Tensor | None
    sampler: str

    @property
    def k(self) -> int:
        return int(self.indices.shape[1])

    @property
    def rows(self) -> torch.Tensor:
        """(B, K) int64 rows of the drawn pixels."""
        return self.indices // self.depth.shape[2]

    @property
    def cols(self) -> torch.Tensor:
        """(B, K) int64 columns of the drawn pixels."""
        return self.indices % self.depth.shape[2]

    @property
    def mask(self) -> torch.Tensor:
        """(B, H, W) bool, True at the drawn pixels."""
        flat = torch.zeros(self.depth.flatten(1).shape, dtype=torch.bool, device=self.depth.device)
        return flat.scatter_(1, self.indices, True).view(self.depth.shape)

    @property
    def values(self) -> torch.Tensor:
        """(B, K) float32 depths at the drawn pixels, in draw order."""
        return self.depth.flatten(1).gather(1, self.indices)


def weighted_without_replacement(
    weights: torch.Tensor, k: int, generator: torch.Generator | None = None
) -> torch.Tensor:
    """(B, K) int64 indices: K distinct draws per row ∝ ``weights``, in draw order.

    Parameters
    ----------
    weights : (B, N) non-negative finite weights; every row needs at least K positive ones,
        else :class:`~geosparse.errors.NotEnoughPixelsError`.
    generator : a :class:`torch.Generator` on the weights' device, for reproducible draws.
    """
    positive = weights > 0
    available = positive.sum(dim=1)
    if bool((available < k).any()):
        short = int(available.argmin())
        raise NotEnoughPixelsError(
            f"asked for k={k} samples but sample {short} of the batch has only "
            f"{int(available[short])} pixels that can be drawn; lower k"
        )
    exponential = torch.empty(weights.shape, dtype=torch.float32, device=weights.device)
    exponential.exponential_(generator=generator)
    # log keys keep tiny weights finite (E / w would overflow float32 below ~1e-38)
    keys = torch.where(positive, exponential.log() - weights.float().log(), torch.inf)
    return keys.topk(k, dim=1, largest=False, sorted=True).indices


@torch.no_grad()
def sample(
    depth,
    k: int,
    *,
    sampler: str = "geometry",
    intrinsics=None,
    generator: torch.Generator | None = None,
    beta: float = DEFAULT_BETA,
    window: int = DEFAULT_NORMALS.window,
    min_points: int = DEFAULT_NORMALS.min_points,
    allow_nonfinite: bool = False,
) -> BatchSample:
    """Draw exactly K distinct pixels from every depth map of a batch.

    Parameters
    ----------
    depth : (B, H, W) float tensor, metres, 0 = missing, on CPU or CUDA. NaN/inf raise
        unless ``allow_nonfinite``.
    k : pixels per sample (> 0); more than a sample can give raises
        :class:`~geosparse.errors.NotEnoughPixelsError`.
    sampler : ``"geometry"`` (∝ cos^β θ, the paper's) or ``"uniform"`` (valid pixels, every
        K-subset equally likely).
    intrinsics : one :class:`~geosparse.Intrinsics`, a list of B, or a (B, 4) tensor
        ``fx, fy, cx, cy``; needed by ``geometry``.
    generator : :class:`torch.Generator` on the depth's device; same seed, same draws.
    beta, window, min_points : options of ``geometry``: cos^β θ in window mode. The NumPy
        path's radius mode and optional reliability terms (curvature, distance, edges,
        semantic) are not offered here; use :class:`SparseDepthTransform` for those.

    Returns
    -------
    :class:`BatchSample` on the device of ``depth`` (no autograd graph).
    """
    if sampler not in SAMPLERS:
        raise UnknownNameError(f"unknown batched sampler {sampler!r}; choose one of {', '.join(SAMPLERS)}")
    if isinstance(k, bool) or int(k) != k or k <= 0:
        raise ConfigError(f"k must be a positive integer, got {k!r}")
    depth = as_depth_batch(depth, allow_nonfinite=allow_nonfinite)
    if sampler == "geometry":
        if intrinsics is None:
            raise ConfigError("the geometry sampler needs camera intrinsics (intrinsics=...)")
        weights = angle_score(estimate_normals(depth, intrinsics, window=window, min_points=min_points), beta)
    else:
        weights = None
    draw_from = (depth > 0).float() if weights is None else weights
    indices = weighted_without_replacement(draw_from.flatten(1), int(k), generator)
    flat = depth.flatten(1)
    sparse = torch.zeros_like(flat).scatter_(1, indices, flat.gather(1, indices))
    return BatchSample(sparse.view(depth.shape), indices, weights, sampler)
