"""Samplers that spread the K pixels over the image (this module gathers them; the code is in
:mod:`.stratified` and :mod:`.poisson_disk`).

- ``stratified``: the image is cut into ≈ K cells of (nearly) equal area on an aspect-aware
  grid; every cell with drawable pixels gets ⌊K/C⌋ or ⌈K/C⌉ samples (C such cells, the
  extra ones to cells chosen uniformly at random), a cell with fewer drawable pixels than
  its share hands the rest to the other cells, again uniformly at random, so empty cells
  bias nothing. Inside a cell the pixels are drawn uniformly (default), by successive draws
  ∝ reliability (``weight=geometry``), or the most reliable are taken, ties at random
  (``weight=geometry,pick=max``). When K ≤ C every cell receives at most one sample. One
  pass counts the drawable pixels of each cell, a second draws inside the cells that have
  a quota. With ``weight=geometry`` and the default kind of reliability the cells are scored
  only where the counts bind and the draws inside them are made by rejection
  (:func:`stratified_by_proposal`): the same law, with normals for a few pixels a cell.
- ``poisson-disk``: blue noise (Xiong et al. 2020) with a guaranteed spacing: **every pair of
  the K pixels is at least r pixels apart**. Pixels are accepted one at a time, each drawn
  uniformly (or ∝ reliability with ``weight=geometry``) among the candidates that are at
  least r from every pixel accepted so far — the law of dart throwing in the order of
  successive draws (weighted) without replacement. When no candidate is left (the accepted
  set is maximal) before K are accepted, r shrinks and the throwing goes on among the
  candidates now at least r from all accepted ones (relaxation dart throwing, McCool & Fiume
  1992): see :func:`poisson_disk_indices` for the radii. The radius reported is the last
  one, so the K pixels are pairwise ≥ r apart, and ``r ≥ max(1, √(N/(πK)) − 1/√2)`` with N
  the drawable pixels (a maximal set of radius r covers every candidate with disks of at
  most π(r + 1/√2)² pixels, so it has ≥ K pixels whenever that is ≤ N/K, and r never
  shrinks below that). ``min_distance=r`` fixes r instead (plain dart throwing, which may
  give fewer than K). With ``weight=geometry`` N is the number of pixels with depth, which
  is known without scoring them (on the real frames it exceeds the pixels of positive
  reliability by at most 4 in 285 001), and with the default kind of reliability each pixel
  is scored only when it is drawn (:func:`poisson_disk_by_proposal`).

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
