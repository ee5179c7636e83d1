"""The paper's sampler and its baseline (docs/method.md, The sampler).

- ``uniform``: K distinct valid pixels, every K-subset equally likely (Marigold-DC's protocol).
- ``geometry``: K distinct pixels by successive draws without replacement ∝ the reliability
  ``cos^β θ`` (times the optional terms, none by default), with the options of
  :data:`~geosparse.geometry.reliability.ReliabilityOptions`. With the default kind of reliability
  the draws are made by rejection from uniform proposals (:mod:`.proposals`), which computes
  normals only at the proposed pixels; the sample's ``weights`` map is then computed when it
  is first asked for.

:func:`geometry_weights` is the reliability of a request, shared by every sampler that weights
by it.
"""

from __future__ import annotations

from dataclasses import fields
from functools import partial

import numpy as np

from ..compat import Unpack
from ..geometry import NormalOptions, ReliabilityOptions, reliability
from .draws import uniform_without_replacement, weighted_without_replacement
from .proposals import proposal_draws, window_options
from .registry import SampleRequest, register_sampler

__all__ = ["geometry_weights"]

_NEIGHBOURHOOD = tuple(f.name for f in fields(NormalOptions))


def geometry_weights(request: SampleRequest, **options: Unpack[ReliabilityOptions]) -> np.ndarray:
    """(H, W) float32 reliability of the request's pixels: cos^β θ, times the optional terms of
    :func:`~geosparse.geometry.reliability.reliability` (the semantic term uses ``request.labels``)."""
    neighbourhood = NormalOptions(**{name: options.pop(name) for name in _NEIGHBOURHOOD if name in options})
    return reliability(request.surface_normals(neighbourhood), labels=request.labels, **options)


@register_sampler("uniform")
def _uniform(request: SampleRequest, rng: np.random.Generator):
    """K distinct valid pixels, every K-subset equally likely (Marigold-DC's protocol)."""
    candidates = np.flatnonzero(request.valid)
    k = request.checked_k(candidates.size)
    return uniform_without_replacement(candidates, k, rng), None


@register_sampler("geometry")
def _geometry(request: SampleRequest, rng: np.random.Generator, **options: Unpack[ReliabilityOptions]):
    """The paper's sampler: K distinct pixels drawn without replacement ∝ cos^β θ
    (times the optional reliability terms, none by default)."""
    window = window_options(request, options)
    drawn = np.empty(0, dtype=np.int64) if window is None else proposal_draws(request, request.k, rng, window)
    if drawn.size == request.k:
        return drawn, partial(geometry_weights, request, **options)
    # too few accepted proposals (or a reliability that needs the whole map): the rest from the urn
    score = geometry_weights(request, **options)
    rest = score.copy()
    rest.ravel()[drawn] = 0
    k = request.checked_k(drawn.size + int(np.count_nonzero(rest > 0)), "pixels with a positive reliability")
    return np.concatenate([drawn, weighted_without_replacement(rest, k - drawn.size, rng)]), score
