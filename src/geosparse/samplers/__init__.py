"""Choosing the K sparse pixels: the sampler registry and the built-in samplers.

- :data:`DEFAULT_SAMPLER` (from :mod:`geosparse.defaults`): the one default of every entry point.
- :mod:`.registry`: :func:`sample`, :func:`register_sampler`, :func:`check_sampler_spec`,
  :class:`SampleRequest`, :class:`SparseSample`; it knows no sampler.
- :mod:`.urn`: the weighted urn (draw ∝ weight, take out) the numba kernels draw from.
- :mod:`.draws`: successive weighted draws without replacement, and uniform draws.
- :mod:`.paper`: ``uniform`` and ``geometry`` (docs/method.md, The sampler).
- :mod:`.spatial`: ``stratified`` (:mod:`.stratified`) and ``poisson-disk`` (:mod:`.poisson_disk`),
  drawing by :mod:`.weighting`.
- :mod:`.baselines`: ``bernoulli``, ``stereo`` and ``mixture``.
- :mod:`.given`: ``given``, the frame's own sparse points (a dataset's hints, LiDAR, ...).
- :mod:`.lidar`: ``lidar``, the returns of a rotating multi-beam LiDAR's scan (:mod:`.lidar_scan`).

Importing this package imports the sampler modules, which register their samplers.
"""

from ..defaults import BASELINE_SAMPLER, COMPARED_SAMPLERS, DEFAULT_SAMPLER, PAPER_SAMPLER
from . import baselines, given, lidar, paper, spatial  # noqa: F401  (they register their samplers)
from .registry import (
    SAMPLERS,
    SampleRequest,
    SparseSample,
    available_samplers,
    check_sampler_spec,
    make_rng,
    register_sampler,
    resolved_sampler_spec,
    sample,
)

#: The earlier name of :data:`DEFAULT_SAMPLER` (the same object), kept for existing callers.
RECOMMENDED_SAMPLER = DEFAULT_SAMPLER

__all__ = [
    "SAMPLERS",
    "sample",
    "SparseSample",
    "SampleRequest",
    "register_sampler",
    "available_samplers",
    "check_sampler_spec",
    "resolved_sampler_spec",
    "make_rng",
    "DEFAULT_SAMPLER",
    "PAPER_SAMPLER",
    "BASELINE_SAMPLER",
    "COMPARED_SAMPLERS",
    "RECOMMENDED_SAMPLER",
]
