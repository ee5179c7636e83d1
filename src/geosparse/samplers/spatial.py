"""Samplers that spread the K pixels over the image (this module gathers them; the code is in
:mod:`.stratified` and :mod:`.poisson_disk`).

- ``stratified``: the image cut into ≈ K cells of (nearly) equal area, each cell with
  drawable pixels getting ⌊K/C⌋ or ⌈K/C⌉ samples (the law is in :mod:`.stratified`);
- ``poisson-disk``: blue noise with every pair of the K pixels at least r pixels apart,
  by relaxation dart throwing (the law and the radius bound are in :mod:`.poisson_disk`).

With ``weight=geometry`` both take the options of
:data:`~geosparse.geometry.reliability.ReliabilityOptions` (β, neighbourhood, optional terms).
"""

from __future__ import annotations

from .poisson_disk import (
    SHRINK_LEAST,
    SHRINK_MOST,
    START_FACTOR,
    MinDistance,
    poisson_disk_by_proposal,
    poisson_disk_indices,
    poisson_disk_radius_bound,
    poisson_disk_start_radius,
)
from .stratified import allocate_quotas, cell_of, stratified_by_proposal, stratified_grid, stratified_indices
from .weighting import Weight, drawable_weights, pixel_weights

__all__ = [
    "stratified_grid",
    "cell_of",
    "allocate_quotas",
    "stratified_indices",
    "stratified_by_proposal",
    "poisson_disk_indices",
    "poisson_disk_by_proposal",
    "poisson_disk_radius_bound",
    "poisson_disk_start_radius",
    "MinDistance",
    "Weight",
    "START_FACTOR",
    "SHRINK_LEAST",
    "SHRINK_MOST",
    "pixel_weights",
    "drawable_weights",
]
