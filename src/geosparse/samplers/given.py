"""``given``: the frame's own sparse points instead of points drawn from the dense map.

Some benchmarks come with their sparse input: Marigold-DC's processed NYU folder holds 500
precomputed points per frame (``sparse/NAME.npy``: metres at the hint pixels, 0 elsewhere; its
pipeline takes every pixel > 0 as a hint with that depth), KITTI depth completion has its LiDAR
scans, VOID its visual-inertial points. The ``given`` sampler chooses among those N points, and
the depth of each chosen pixel is the given map's value there (the measurement), not the dense
map's.

- ``given``: K of the N points, every K-subset equally likely, in random order, as for every
  other sampler K is the number of points drawn. K = N gives exactly the given points (the
  output equals the given map); K < N a uniform sub-sample; K > N raises
  :class:`~geosparse.errors.NotEnoughPixelsError` unless ``allow_fewer`` (then all N).
- ``given:all=true``: all N points, however many a frame has (LiDAR, visual-inertial points:
  the count differs from frame to frame); K is not used. Pixels in raster order.

A frame without given points (none passed, or a map that is 0 everywhere) is an error in both.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, NotEnoughPixelsError, Remedy
from .draws import uniform_without_replacement
from .registry import SampleRequest, register_sampler

__all__: list[str] = []


@register_sampler("given", values_from="given")
def _given(request: SampleRequest, rng: np.random.Generator, *, all: bool = False):
    """K of the frame's own sparse points, uniformly (``all=true``: every one of them)."""
    points = np.flatnonzero(_given_map(request) > 0)
    if points.size == 0:
        raise NotEnoughPixelsError(
            "the given sparse depth has no point (it is 0 everywhere); check the frame's sparse "
            "file, or use a sampler that draws from the dense depth (uniform, geometry, ...)"
        )
    if all:
        return points, None
    if request.k > points.size and not request.allow_fewer:
        raise NotEnoughPixelsError(
            f"asked for k={request.k} of the given points but the frame has {points.size}; use "
            f"k={points.size} to take exactly them, given:all=true to take all of a frame's points "
            "whatever their number, or allow_fewer",
            remedies=(Remedy("or allow_fewer", "allow_fewer", "or {flag}"),),
        )
    return uniform_without_replacement(points, min(request.k, points.size), rng), None


def _given_map(request: SampleRequest) -> np.ndarray:
    if request.given is None:
        raise ConfigError(
            "the given sampler draws from a frame's own sparse points and there are none here: pass "
            "sample(..., given=SPARSE) or `geosparse sample --given FILE`; dataset frames carry them "
            "in frame.extra['sparse'] (marigold-folder: sparse/NAME.npy)"
        )
    return request.given
