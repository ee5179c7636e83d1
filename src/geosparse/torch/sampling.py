"""Batched sparse-depth draws in torch (docs/method.md, The sampler, and the coverage-aware samplers).

Every sample of a batch gets exactly K distinct pixels. ``geometry`` and ``uniform`` draw
without replacement with probability ∝ their weights (successive draws) by the
Efraimidis–Spirakis keys ``log E − log w`` with E ~ Exp(1): the K smallest keys (``topk``) are
distributed exactly as K successive weighted draws, in draw order. Weight 0 is never drawn.
``stratified`` and ``poisson-disk`` (the recommended ``poisson-disk:weight=geometry``) are the
batched forms of the NumPy samplers, with their laws (:mod:`geosparse.torch.spatial`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ..defaults import DEFAULT_SAMPLER
from ..errors import ConfigError, NotEnoughPixelsError, UnknownNameError
from ..geometry import DEFAULT_BETA, DEFAULT_NORMALS
from ..limits import check_count
from ..options import check_value, parse_spec
from ..samplers.spatial import MinDistance
from ._checks import BatchIntrinsics, as_depth_batch
from .normals import estimate_normals
from .reliability import angle_score
from .spatial import poisson_disk_draws, stratified_draws

__all__ = ["BatchSample", "sample", "weighted_without_replacement", "SAMPLERS"]

#: Samplers of the batched path: the paper's ``geometry`` sampler, the ``uniform`` baseline,
#: and the coverage-aware ``stratified`` and ``poisson-disk`` (option ``weight``: ``uniform``
#: or ``geometry``; ``poisson-disk`` also ``min_distance``).
SAMPLERS = ("geometry", "uniform", "stratified", "poisson-disk")
_OPTIONS = {
    "geometry": {"beta", "window", "min_points"},
    "uniform": set(),
    "stratified": {"weight", "beta", "window", "min_points"},
    "poisson-disk": {"weight", "min_distance", "beta", "window", "min_points"},
}
_WEIGHTS = ("uniform", "geometry")


@dataclass(frozen=True)
class BatchSample:
    """The sparse depth drawn from a batch of dense maps.

    Attributes
    ----------
    depth : (B, H, W) float32 metres: the input depth at the K drawn pixels, 0 elsewhere.
    indices : (B, K) int64 flat pixel indices (row·W + col) in draw order.
    weights : (B, H, W) float32 per-pixel scores the sampler used, or None (uniform).
    sampler : the sampler's specification.
    radius : (B,) float64 Poisson-disk radius in pixels (all pairs of a sample are at least
        this far apart), or None for the other samplers.
    """

    depth: torch.Tensor
    indices: torch.Tensor
    weights: torch.Tensor | None
    sampler: str
    radius: torch.Tensor | None = None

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
    depth: torch.Tensor,
    k: int,
    *,
    sampler: str = DEFAULT_SAMPLER,
    intrinsics: BatchIntrinsics | None = None,
    generator: torch.Generator | None = None,
    beta: float = DEFAULT_BETA,
    window: int = DEFAULT_NORMALS.window,
    min_points: int = DEFAULT_NORMALS.min_points,
    allow_nonfinite: bool = False,
    parallel: bool | None = None,
) -> BatchSample:
    """Draw exactly K distinct pixels from every depth map of a batch.

    Parameters
    ----------
    depth : (B, H, W) float tensor, metres, 0 = missing, on CPU or CUDA. NaN/inf raise
        unless ``allow_nonfinite``.
    k : pixels per sample (> 0); more than a sample can give raises
        :class:`~geosparse.errors.NotEnoughPixelsError`.
    sampler : a name of :data:`SAMPLERS`, with options as in the NumPy path
        (``"poisson-disk:weight=geometry"``, ``"geometry:beta=2"``): ``"geometry"`` (∝ cos^β θ,
        the paper's), ``"uniform"`` (valid pixels, every K-subset equally likely),
        ``"stratified"`` and ``"poisson-disk"`` (``weight=uniform|geometry``; ``min_distance``
        for a fixed Poisson-disk radius). ``pick=max`` of the NumPy stratified sampler is not
        offered. Default :data:`~geosparse.samplers.DEFAULT_SAMPLER`, as everywhere.
    intrinsics : one :class:`~geosparse.Intrinsics`, a list of B, or a (B, 4) tensor
        ``fx, fy, cx, cy``; needed by every geometry weighting.
    generator : :class:`torch.Generator` on the depth's device; same seed, same draws.
    beta, window, min_points : cos^β θ in window mode, for the samplers weighting by
        geometry (options of the same names in ``sampler`` take precedence). The NumPy path's
        radius mode and optional reliability terms (curvature, distance, edges, semantic) are
        not offered here; use :class:`SparseDepthTransform` for those.
    parallel : for ``stratified`` and ``poisson-disk``: tensor operations over the whole
        batch (the default on CUDA), or the NumPy samplers' kernels sample by sample (the
        default on CPU, where they are much faster); the same laws either way.

    Returns
    -------
    :class:`BatchSample` on the device of ``depth`` (no autograd graph).

    Examples
    --------
    >>> import torch
    >>> from geosparse import Intrinsics
    >>> from geosparse.torch import sample
    >>> depth = torch.full((2, 24, 32), 2.0)
    >>> seeded = torch.Generator().manual_seed(0)
    >>> drawn = sample(depth, 50, intrinsics=Intrinsics(30, 30, 16, 12), generator=seeded)
    >>> drawn.indices.shape, (drawn.depth > 0).sum(dim=(1, 2)).tolist()
    (torch.Size([2, 50]), [50, 50])
    """
    name, options = parse_spec(sampler)
    if name not in SAMPLERS:
        raise UnknownNameError(f"unknown batched sampler {name!r}; choose one of {', '.join(SAMPLERS)}")
    unknown = sorted(set(options) - _OPTIONS[name])
    if unknown:
        raise ConfigError(
            f"unknown options {unknown} for the batched sampler {name!r}; "
            f"it takes {sorted(_OPTIONS[name]) or 'none'}"
        )
    k = check_count(k, "k")
    weight = options.pop("weight", "geometry" if name == "geometry" else "uniform")
    if weight not in _WEIGHTS:
        raise ConfigError(f"weight must be one of {', '.join(_WEIGHTS)}, got {weight!r}")
    min_distance = options.pop("min_distance", None)
    if min_distance is not None:
        min_distance = check_value(min_distance, MinDistance, "min_distance")
    geometry = {"beta": beta, "window": window, "min_points": min_points, **options}
    if weight == "uniform" and options:
        raise ConfigError(f"options {sorted(options)} only apply with weight=geometry")
    depth = as_depth_batch(depth, allow_nonfinite=allow_nonfinite)
    if weight == "geometry":
        if intrinsics is None:
            raise ConfigError(
                f"the {name} sampler with geometry weights needs camera intrinsics (intrinsics=...)"
            )
        normals = estimate_normals(
            depth, intrinsics, window=geometry["window"], min_points=geometry["min_points"]
        )
        weights = angle_score(normals, geometry["beta"])
    else:
        weights = None
    draw_from = (depth > 0).float() if weights is None else weights
    radius = None
    if name == "stratified":
        indices = stratified_draws(draw_from, int(k), generator, parallel)
    elif name == "poisson-disk":
        # with geometry weights the radii come from the pixels with depth, as in the NumPy sampler
        schedule = None if weights is None else (depth > 0).flatten(1).sum(dim=1).tolist()
        indices, radius = poisson_disk_draws(draw_from, int(k), generator, min_distance, parallel, schedule)
    else:
        indices = weighted_without_replacement(draw_from.flatten(1), int(k), generator)
    flat = depth.flatten(1)
    sparse = torch.zeros_like(flat).scatter_(1, indices, flat.gather(1, indices))
    return BatchSample(sparse.view(depth.shape), indices, weights, sampler, radius)
