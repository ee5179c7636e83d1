"""Batched coverage-aware draws in torch: ``stratified`` and ``poisson-disk``, on CPU or CUDA.

Both draw from per-pixel weights of a batch (the reliability ``cos^β θ`` for
``weight=geometry``, 1 on the valid pixels for ``weight=uniform``) with the laws of the NumPy
samplers of :mod:`geosparse.samplers.spatial`; the random streams differ.

- :func:`stratified_draws`: the grid of :func:`~geosparse.samplers.spatial.stratified_grid`,
  quotas split as :func:`~geosparse.samplers.spatial.allocate_quotas` does (equal shares, the
  remainder to cells chosen uniformly at random, round after round), and inside every cell
  its quota of successive draws ∝ weight, as the ``quota`` smallest Efraimidis–Spirakis keys
  E / w (E ~ Exp(1)) of the cell. Returned in random order.
- :func:`poisson_disk_draws`: dart throwing with relaxation. Within a phase at radius r, the
  NumPy kernel accepts pixels one by one, each drawn ∝ weight among the candidates at least r
  from all accepted ones; that is dart throwing in the order of fresh keys E / w, whose
  accepted set is the lexicographically first maximal r-separated set in key order. Here it is
  built in parallel rounds: on a grid of cells of side ⌊r/√2⌋ (two pixels of a cell are closer
  than r), a cell's live pixel of least key is accepted when its key is the least of all cells
  within reach r (a max-pool of the negated keys; on equal keys only the first cell); it is
  then a local minimum among the live pixels, so it
  belongs to that maximal set, and the global least key is always accepted. Accepted pixels
  take out every live pixel closer than r. The phase's accepted pixels in key order are the
  NumPy kernel's acceptance order; a phase stops as soon as the pixels still needed are known
  (accepted with a key below every live key), or when no live pixel is left, and then r
  shrinks by the NumPy rule (same start radius, same factors, same bound) for the next phase.
  So every sample's pixels are pairwise ≥ its final radius apart.

On CPU both run, by default, the NumPy samplers' numba kernels sample by sample instead (the
same laws; far faster there than rounds of tensor operations), seeded from the torch
generator; ``parallel=True`` forces the tensor version anywhere.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch

from ..errors import NotEnoughPixelsError
from ..samplers.spatial import (
    SHRINK_LEAST,
    SHRINK_MOST,
    cell_of,
    poisson_disk_indices,
    poisson_disk_radius_bound,
    poisson_disk_start_radius,
    stratified_grid,
    stratified_indices,
)

__all__ = ["draw_keys", "stratified_draws", "poisson_disk_draws", "allocate_quotas", "dart_throwing_by_keys"]

#: Largest number of (accepted pixel, disk offset) pairs stamped at once (memory of a round).
_STAMP_CHUNK = 1 << 22


def draw_keys(weights: torch.Tensor, live: torch.Tensor, generator) -> torch.Tensor:
    """float64 Efraimidis–Spirakis keys E / w on ``live`` pixels, +inf elsewhere."""
    exponential = torch.empty(weights.shape, dtype=torch.float64, device=weights.device)
    exponential.exponential_(generator=generator)
    return torch.where(live, exponential / weights.to(torch.float64), torch.inf)


def _numpy_generators(batch: int, generator, device) -> list[np.random.Generator]:
    """One NumPy generator per sample, seeded from the torch ``generator``."""
    seeds = torch.randint(0, 2**62, (batch,), generator=generator, device=device).tolist()
    return [np.random.default_rng(seed) for seed in seeds]


def _use_rounds(parallel: bool | None, weights: torch.Tensor) -> bool:
    return weights.device.type != "cpu" if parallel is None else bool(parallel)


def _check_available(weights: torch.Tensor, k: int) -> torch.Tensor:
    available = (weights > 0).flatten(1).sum(dim=1)
    if bool((available < k).any()):
        short = int(available.argmin())
        raise NotEnoughPixelsError(
            f"asked for k={k} samples but sample {short} of the batch has only "
            f"{int(available[short])} pixels that can be drawn; lower k"
        )
    return available


# ----------------------------------------------------------------------------- stratified
def allocate_quotas(capacity: torch.Tensor, k: int, generator=None) -> torch.Tensor:
    """(B, C) int64 samples per cell, summing to ``k`` in every row, never above ``capacity``.

    The rule of :func:`geosparse.samplers.spatial.allocate_quotas`, for every row at once:
    each round splits what is left equally over the cells with room, the remainder going to
    as many of them chosen uniformly at random; excess returns to the next round.
    ``capacity`` : (B, C) int64 with row sums ≥ k.
    """
    quota = torch.zeros_like(capacity)
    left = torch.full((capacity.shape[0],), int(k), dtype=torch.int64, device=capacity.device)
    while bool((left > 0).any()):
        room = quota < capacity
        n_open = room.sum(dim=1).clamp(min=1)
        share, extra = left // n_open, left % n_open
        # a uniformly random ranking of the open cells; the first `extra` get one more
        noise = torch.rand(capacity.shape, generator=generator, device=capacity.device, dtype=torch.float64)
        rank = torch.where(room, noise, 2.0).argsort(dim=1).argsort(dim=1)
        add = torch.where(room, share[:, None] + (rank < extra[:, None]), 0)
        add = torch.minimum(add, capacity - quota) * (left > 0)[:, None]
        quota += add
        left -= add.sum(dim=1)
    return quota


@functools.lru_cache(maxsize=16)
def _cell_layout(shape: tuple[int, int], k: int, device: str) -> tuple[torch.Tensor, torch.Tensor]:
    """(C, S) flat pixel indices of every cell of the stratified grid (S: the largest cell),
    padded with H·W, and (H·W,) the cell of every pixel."""
    h, w = shape
    row_edges, col_edges = stratified_grid(shape, k)
    cell = cell_of(*np.divmod(np.arange(h * w), w), row_edges, col_edges)
    order = np.argsort(cell, kind="stable")
    counts = np.bincount(cell, minlength=(row_edges.size - 1) * (col_edges.size - 1))
    position = np.arange(h * w) - np.repeat(np.cumsum(counts) - counts, counts)
    table = np.full((counts.size, counts.max()), h * w, dtype=np.int64)
    table[cell[order], position] = order
    return torch.from_numpy(table).to(device), torch.from_numpy(cell).to(device)


def stratified_draws(
    weights: torch.Tensor, k: int, generator=None, parallel: bool | None = None
) -> torch.Tensor:
    """(B, K) int64 flat pixel indices: the stratified sampler for every sample of a batch.

    weights : (B, H, W) non-negative; a pixel is drawable where its weight is > 0. Inside a
    cell the draws are successive ∝ weight (equal weights: uniform). Every row needs ≥ K
    drawable pixels (else :class:`~geosparse.errors.NotEnoughPixelsError`). Random order.
    parallel : tensor operations for the whole batch (default on CUDA), or False for the
        NumPy kernel sample by sample (default on CPU).
    """
    batch, h, w = weights.shape
    _check_available(weights, k)
    if not _use_rounds(parallel, weights):
        rngs = _numpy_generators(batch, generator, weights.device)
        rows = [
            stratified_indices(np.ascontiguousarray(weights[b].cpu().numpy()), k, rngs[b])
            for b in range(batch)
        ]
        return torch.from_numpy(np.stack(rows)).to(weights.device)
    table, cell = _cell_layout((h, w), k, str(weights.device))
    flat = weights.flatten(1)
    capacity = torch.zeros(batch, table.shape[0], dtype=torch.int64, device=weights.device)
    capacity.scatter_add_(1, cell.expand(batch, -1), (flat > 0).to(torch.int64))
    quota = allocate_quotas(capacity, k, generator)
    keys = draw_keys(flat, flat > 0, generator)
    padded = torch.cat([keys, torch.full((batch, 1), torch.inf, dtype=keys.dtype, device=keys.device)], dim=1)
    most = int(quota.max())
    smallest = padded[:, table].topk(most, dim=2, largest=False, sorted=True).indices  # (B, C, most)
    chosen = table.expand(batch, -1, -1).gather(2, smallest)
    taken = torch.arange(most, device=weights.device) < quota[:, :, None]
    chosen = chosen[taken].view(batch, k)
    order = torch.rand(batch, k, generator=generator, device=weights.device).argsort(dim=1)
    return chosen.gather(1, order)


# ----------------------------------------------------------------------------- Poisson disk
def _disk_offsets(radius: float, device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """dy, dx (int64) and d² of every integer offset with d² < radius²."""
    reach = math.ceil(radius)
    dy, dx = torch.meshgrid(
        torch.arange(-reach, reach + 1, device=device),
        torch.arange(-reach, reach + 1, device=device),
        indexing="ij",
    )
    d2 = dy * dy + dx * dx
    inside = d2 < radius * radius
    return dy[inside], dx[inside], d2[inside]


def dart_throwing_by_keys(
    keys: torch.Tensor, width: int, r2: torch.Tensor, needed: torch.Tensor, nearest: torch.Tensor
) -> tuple[list[torch.Tensor], torch.Tensor]:
    """One phase of dart throwing in key order, for every sample of a batch.

    Parameters
    ----------
    keys : (B, N) float64, finite on the live pixels (+inf elsewhere); flat pixels of rows of
        ``width``. Sequential dart throwing visits the live pixels by increasing key and
        accepts a pixel when it is at least √r2 from every pixel accepted before.
    r2 : (B,) float64 squared radius of every sample.
    needed : (B,) int64: how many accepted pixels a sample needs; its phase stops once they
        are known.
    nearest : (B, N) int32, lowered in place to the squared distance to the pixels accepted
        here, where closer than √r2.

    Returns
    -------
    (accepted, jammed): per sample the flat indices accepted, by increasing key, and (B,)
    bool, True where the live pixels ran out with fewer than ``needed`` accepted. The first
    ``needed`` (all of them where jammed) are those of sequential dart throwing; later ones
    may not be (a pixel of a smaller key can still be accepted after them).
    """
    batch, n = keys.shape
    device = keys.device
    height = n // width
    radii = r2.sqrt()
    side = max(1, int(float(radii.min()) / math.sqrt(2.0)))
    # a pixel closer than r to one in cell (i, j) lies in a cell within `reach` cells
    reach = max(1, math.ceil((float(radii.max()) - 1.0) / side))
    cells_h, cells_w = -(-height // side), -(-width // side)
    padded = torch.full((batch, cells_h * side, cells_w * side), torch.inf, dtype=keys.dtype, device=device)
    padded[:, :height, :width] = keys.view(batch, height, width)
    live = (
        padded.view(batch, cells_h, side, cells_w, side)
        .permute(0, 1, 3, 2, 4)
        .reshape(batch, cells_h, cells_w, side * side)
    )
    # pixel coordinates of every slot of the cell layout
    slot = torch.arange(side * side, device=device)
    cell_rows = torch.arange(cells_h, device=device)[:, None, None] * side + slot // side
    cell_cols = torch.arange(cells_w, device=device)[None, :, None] * side + slot % side
    dy, dx, d2 = _disk_offsets(float(radii.max()), device)
    own = torch.arange(cells_h * cells_w, device=device).view(cells_h, cells_w)
    rounds_b, rounds_key, rounds_pixel = [], [], []
    counts = torch.zeros(batch, dtype=torch.int64, device=device)
    active = torch.ones(batch, dtype=torch.bool, device=device)
    jammed = torch.zeros(batch, dtype=torch.bool, device=device)
    while bool(active.any()):
        least, where = live.min(dim=3)  # (B, Hc, Wc)
        # the least key within reach, and the first cell holding it (so equal keys never both pass)
        _, first = torch.nn.functional.max_pool2d(
            -least[:, None], 2 * reach + 1, stride=1, padding=reach, return_indices=True
        )
        accept = (first[:, 0] == own) & torch.isfinite(least) & active[:, None, None]
        b, ci, cj = accept.nonzero(as_tuple=True)
        s = where[b, ci, cj]
        y, x = cell_rows[ci, 0, s], cell_cols[0, cj, s]
        rounds_b.append(b)
        rounds_key.append(least[b, ci, cj])
        rounds_pixel.append(y * width + x)
        counts += torch.bincount(b, minlength=batch)
        _stamp(live, nearest, b, y, x, r2, dy, dx, d2, side, height, width)
        # a sample is settled once `needed` of its accepted keys lie below its least live key
        lowest_live = live.flatten(1).min(dim=1).values
        all_b, all_key = torch.cat(rounds_b), torch.cat(rounds_key)
        below = torch.bincount(all_b[all_key < lowest_live[all_b]], minlength=batch)
        out_of_pixels = ~torch.isfinite(lowest_live)
        settled = active & ((below >= needed) | out_of_pixels)
        jammed |= settled & out_of_pixels & (counts < needed)
        active &= ~settled
    all_b, all_key, all_pixel = torch.cat(rounds_b), torch.cat(rounds_key), torch.cat(rounds_pixel)
    # by sample, then by key: the acceptance order of sequential dart throwing
    order = torch.argsort(all_key, stable=True)
    order = order[torch.argsort(all_b[order], stable=True)]
    accepted = list(all_pixel[order].split(torch.bincount(all_b, minlength=batch).tolist()))
    return accepted, jammed


def _stamp(live, nearest, b, y, x, r2, dy, dx, d2, side, height, width) -> None:
    """Take out of ``live`` (cell layout) the pixels closer than √r2[b] to each accepted (y, x)
    of sample b, and lower their ``nearest``."""
    cells_w = live.shape[2]
    per_point = max(1, _STAMP_CHUNK // max(1, dy.numel()))
    for start in range(0, b.numel(), per_point):
        part = slice(start, start + per_point)
        pb, ty, tx = b[part, None], y[part, None] + dy, x[part, None] + dx
        ok = (ty >= 0) & (ty < height) & (tx >= 0) & (tx < width) & (d2 < r2[pb])
        pb, ty, tx, dd = pb.expand_as(ty)[ok], ty[ok], tx[ok], d2.expand_as(ty)[ok]
        flat_live = (
            ((pb * live.shape[1] + ty // side) * cells_w + tx // side) * side + ty % side
        ) * side + tx % side
        live.view(-1)[flat_live] = torch.inf
        nearest.view(-1).scatter_reduce_(
            0, pb * (height * width) + ty * width + tx, dd.to(nearest.dtype), "amin"
        )


def poisson_disk_draws(
    weights: torch.Tensor,
    k: int,
    generator=None,
    min_distance: float | None = None,
    parallel: bool | None = None,
    schedule_pixels: list[int] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, K) int64 flat pixel indices in acceptance order and (B,) float64 radii: the
    Poisson-disk sampler (relaxation dart throwing) for every sample of a batch.

    weights : (B, H, W) non-negative; drawable where > 0 (equal weights: uniform draws).
    min_distance : fixed radius (pixels); a sample where fewer than K pixels fit raises
        :class:`~geosparse.errors.NotEnoughPixelsError`. None: the radius of the NumPy
        sampler's relaxation, which always reaches K.
    parallel : rounds of tensor operations for the whole batch (default on CUDA), or False
        for the NumPy kernel sample by sample (default on CPU).
    schedule_pixels : (B,) the N of each sample's radii (default: its positive weights), as
        :func:`~geosparse.samplers.spatial.poisson_disk_indices` takes it.
    All pixels of a sample are pairwise ≥ its radius apart.
    """
    batch, h, w = weights.shape
    available = _check_available(weights, k).tolist()
    schedule = available if schedule_pixels is None else [int(n) for n in schedule_pixels]
    if not _use_rounds(parallel, weights):
        return _poisson_disk_by_kernel(weights, k, generator, min_distance, schedule)
    flat = weights.flatten(1)
    positive = flat > 0
    if min_distance is None:
        radius = [poisson_disk_start_radius((h, w), n, k) for n in schedule]
        floor2 = [poisson_disk_radius_bound(n, k) ** 2 for n in schedule]
    else:
        radius, floor2 = [float(min_distance)] * batch, [float(min_distance) ** 2] * batch
    r2 = [r * r for r in radius]
    nearest = torch.full(flat.shape, torch.iinfo(torch.int32).max, dtype=torch.int32, device=weights.device)
    accepted = [[] for _ in range(batch)]
    todo = list(range(batch))
    while todo:
        index = torch.tensor(todo, device=weights.device)
        radius2 = torch.tensor([r2[i] for i in todo], dtype=torch.float64, device=weights.device)
        part_nearest = nearest[index]
        live = positive[index] & (part_nearest >= radius2[:, None])
        needed = torch.tensor([k - sum(a.numel() for a in accepted[i]) for i in todo], device=weights.device)
        found, jammed = dart_throwing_by_keys(
            draw_keys(flat[index], live, generator), w, radius2, needed, part_nearest
        )
        nearest[index] = part_nearest
        next_todo = []
        for row, sample in enumerate(todo):
            accepted[sample].append(found[row][: int(needed[row])])
            if not bool(jammed[row]):
                continue
            if min_distance is not None:
                raise NotEnoughPixelsError(
                    f"only {sum(a.numel() for a in accepted[sample])} of k={k} pixels of sample {sample} "
                    f"fit at min_distance={min_distance:g} px; lower min_distance or leave it out"
                )
            r2[sample] = _next_radius2(
                r2[sample],
                floor2[sample],
                sum(a.numel() for a in accepted[sample]),
                k,
                nearest[sample],
                positive[sample],
            )
            next_todo.append(sample)
        todo = next_todo
    indices = torch.stack([torch.cat(a) for a in accepted])
    radii = torch.tensor(r2, dtype=torch.float64).sqrt()
    if k == 1 and min_distance is None:
        radii = torch.full((batch,), math.hypot(h, w), dtype=torch.float64)
    return indices, radii.to(weights.device)


def _poisson_disk_by_kernel(weights, k, generator, min_distance, schedule):
    rngs = _numpy_generators(weights.shape[0], generator, weights.device)
    rows, radii = [], []
    for b, rng in enumerate(rngs):
        flat, radius = poisson_disk_indices(
            np.ascontiguousarray(weights[b].cpu().numpy()), k, rng, min_distance, schedule_pixels=schedule[b]
        )
        if flat.size < k:
            raise NotEnoughPixelsError(
                f"only {flat.size} of k={k} pixels of sample {b} fit at min_distance={min_distance:g} px; "
                "lower min_distance or leave it out"
            )
        rows.append(flat)
        radii.append(radius)
    return (
        torch.from_numpy(np.stack(rows)).to(weights.device),
        torch.tensor(radii, dtype=torch.float64, device=weights.device),
    )


def _next_radius2(
    r2: float, floor2: float, count: int, k: int, nearest: torch.Tensor, positive: torch.Tensor
) -> float:
    """The NumPy kernel's shrink after a maximal set of ``count`` < k pixels at r²."""
    factor = min(SHRINK_MOST, max(SHRINK_LEAST, math.sqrt(count / k)))
    new = max(floor2, r2 * factor * factor)
    farthest = int(torch.where(positive, nearest, 0).max())
    return new if farthest >= new else float(farthest)
