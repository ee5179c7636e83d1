"""RGB-guided completion by the colorization optimisation of Levin, Lischinski & Weiss (2004).

This is the method NYU Depth v2 used to in-paint its depth maps. Every pixel r without a
measurement gets the affinity-weighted mean of the depths of its 3×3 neighbours s, where
neighbours of similar intensity weigh more:

    x_r = Σ_s w_rs x_s,   w_rs ∝ exp(−(Y_r − Y_s)² / c_r),   Σ_s w_rs = 1,

Y the grey level in [0, 1]. The scale c_r follows NYU's ``fill_depth_colorization``: 0.6 × the
intensity variance of r's window (centre included), raised where needed so that the most
similar neighbour keeps a weight of at least 0.01, and floored at 2e-6 so flat regions
still smooth. The sparse depths are hard constraints. With L = I − W split into the columns
of unknown (u) and known (k) pixels, the rows of the unknown pixels give the
square sparse system ``L_uu u = −L_uk k`` — the system of Levin et al.'s own code and of NYU's
``fill_depth_colorization`` (which uses a soft constraint instead of a hard one).

The system is not symmetric, and no diagonal scaling makes it so. W = D⁻¹A with A the
unnormalised affinities and D their row sums, and D·L = D − A would be a symmetric graph
Laplacian if A were symmetric; it is not: a_rs = exp(−δ²/c_r) and a_sr = exp(−δ²/c_s) use the
scales of their own rows, which differ wherever the two windows differ (at image edges by
orders of magnitude: a pixel in a flat region, c_r ≈ 2e-6, is all but cut from a neighbour
across an edge, while the neighbour, whose window straddles the edge, is still coupled to it).
So conjugate gradients do not apply, and the solvers are non-symmetric ones:

- ``multigrid`` (the default): GMRES(30), right-preconditioned by one V-cycle of the black-box
  multigrid of :mod:`.multigrid` (operator-dependent interpolation, restriction from Lᵀ, ILU(0)
  smoothing), started from the ``linear`` fill, stopped when the residual of the system itself
  satisfies ‖−L_uk k − L_uu u‖₂ ≤ ``tol``·‖L_uk k‖₂ (default 1e-6, checked on the explicit
  residual, not on the recurrence). On the TUM frame with 500 points and one thread of the
  shared 2-core machine: 18 V-cycles and ≈ 0.55 s at 640×480 (12 and ≈ 0.11 s at 304×228),
  11–19× faster than the direct solve, from which it differs by a median of 0.001 mm, a 99th
  percentile of 2.8 mm and at most 4 mm (``benchmarks/bench_backends_speed.py``,
  docs/speed.md). It converged on all 705 synthetic sensor-protocol units tried (304×228 to
  640×480, five samplers, K = 50–1000), among them the 5 of 108 at 320×240 on which it had
  stagnated while the multigrid's transfer weights were unbounded (:mod:`.multigrid`).
- ``direct``: sparse LU (SuperLU, COLAMD ordering) of L_uu, the reference: 8.5–12 s at
  640×480, ≈ 0.8–1.1 s at 304×228, ≈ 1 GB at its peak at 640×480.
- ``bicgstab``: BiCGSTAB with an incomplete-LU preconditioner (drop 1e-3) to the same relative
  residual: 60–90 s at 640×480 (302 iterations on the TUM frame); kept for comparison.

(The least-squares variant min ‖L x‖², which is symmetric positive-definite and would allow
CG, is a different system with a 5×5 stencil; its direct solve took 49 s, so it is not offered.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import numba
import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import linalg as splinalg

from ..errors import ConfigError
from ..memo import LastFrameCache
from ..options import POSITIVE, Range, check_fields
from . import multigrid
from .interpolation import linear_fill
from .registry import check_inputs, register_backend

__all__ = [
    "ColorizationBackend",
    "colorization_affinity",
    "affinity_weights",
    "colorization_system",
    "frame_weights",
    "grey_level",
]

#: Floor of the affinity scale c_r (grey levels in [0, 1]), as in NYU's code.
MIN_SCALE = 2e-6
#: c_r is this factor times the window's intensity variance, as in NYU's code.
VARIANCE_FACTOR = 0.6
#: Smallest weight of the most similar neighbour, as in NYU's code.
MIN_BEST_WEIGHT = 0.01
#: Krylov vectors kept between GMRES restarts (≈ 77 MB of them at 640×480).
GMRES_RESTART = 30


def grey_level(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 → (H, W) float64 luma (ITU-R BT.601) in [0, 1]."""
    return (rgb.astype(np.float64) @ np.array([0.299, 0.587, 0.114])) / 255.0


def colorization_affinity(grey: np.ndarray) -> sparse.csr_matrix:
    """The row-stochastic affinity matrix W (H·W × H·W) of the 3×3 neighbourhoods.

    Row r holds w_rs for the (up to 8) neighbours s of pixel r; its entries sum to 1.
    """
    h, w = grey.shape
    index = np.arange(h * w).reshape(h, w)
    offsets = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]
    padded = np.pad(grey, 1, mode="edge")
    window = np.stack([padded[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] for dr, dc in offsets + [(0, 0)]])
    inside = np.stack([_inside(h, w, dr, dc) for dr, dc in offsets + [(0, 0)]])
    count = inside.sum(axis=0)
    mean = (window * inside).sum(axis=0) / count
    variance = ((window - mean) ** 2 * inside).sum(axis=0) / count
    closest = np.where(inside[:-1], (window[:-1] - grey) ** 2, np.inf).min(axis=0)
    scale = np.maximum.reduce(
        [VARIANCE_FACTOR * variance, closest / -np.log(MIN_BEST_WEIGHT), np.full_like(variance, MIN_SCALE)]
    )
    rows, cols, vals = [], [], []
    for (dr, dc), ok, neighbour in zip(offsets, inside[:-1], window[:-1], strict=True):
        weight = np.exp(-((neighbour - grey) ** 2) / scale)
        rows.append(index[ok])
        cols.append(index[ok] + dr * w + dc)
        vals.append(weight[ok])
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    affinity = sparse.csr_matrix((vals, (rows, cols)), shape=(h * w, h * w))
    row_sums = np.asarray(affinity.sum(axis=1)).ravel()
    return sparse.diags(1.0 / row_sums) @ affinity


def _inside(h: int, w: int, dr: int, dc: int) -> np.ndarray:
    """(H, W) bool: the neighbour at offset (dr, dc) lies inside the image."""
    r = np.arange(h)[:, None] + dr
    c = np.arange(w)[None, :] + dc
    return (r >= 0) & (r < h) & (c >= 0) & (c < w)


_MIN_WEIGHT_SCALE = -np.log(MIN_BEST_WEIGHT)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _pixel_affinities(grey, i, j, out):
    """out[o] = exp(−(Y_s − Y_r)² / c_r) for r = (i, j) and its neighbours s at o ≠ 4 (o as in
    :func:`affinity_weights`), 0 at o = 4 and outside the image."""
    h, w = grey.shape
    count, total = 0, 0.0
    for o in range(9):
        ni, nj = i + o // 3 - 1, j + o % 3 - 1
        if 0 <= ni < h and 0 <= nj < w:
            count += 1
            total += grey[ni, nj]
    mean = total / count
    variance, closest = 0.0, np.inf
    for o in range(9):
        ni, nj = i + o // 3 - 1, j + o % 3 - 1
        if 0 <= ni < h and 0 <= nj < w:
            variance += (grey[ni, nj] - mean) ** 2
            if o != 4:
                closest = min(closest, (grey[ni, nj] - grey[i, j]) ** 2)
    scale = max(VARIANCE_FACTOR * variance / count, closest / _MIN_WEIGHT_SCALE, MIN_SCALE)
    for o in range(9):
        ni, nj = i + o // 3 - 1, j + o % 3 - 1
        inside = 0 <= ni < h and 0 <= nj < w
        out[o] = np.exp(-((grey[ni, nj] - grey[i, j]) ** 2) / scale) if inside and o != 4 else 0.0


@numba.njit(cache=True, error_model="numpy")
def affinity_weights(grey: np.ndarray) -> np.ndarray:
    """(H, W, 9) float64 unnormalised affinities a_rs = exp(−(Y_s − Y_r)² / c_r) of pixel
    r = (i, j) to its neighbour s = (i + di, j + dj) at o = 3·(di + 1) + (dj + 1); 0 at o = 4
    and outside the image. Row-normalised, these are the entries of :func:`colorization_affinity`.
    """
    h, w = grey.shape
    weights = np.zeros((h, w, 9))
    for i in range(h):
        for j in range(w):
            _pixel_affinities(grey, i, j, weights[i, j])
    return weights


@numba.njit(cache=True, error_model="numpy")
def _normalised_weights(grey):
    """(H, W, 9) float64 w_rs: :func:`affinity_weights` divided by their sum over the 9."""
    h, w = grey.shape
    weights = np.zeros((h, w, 9))
    affinities = np.zeros(9)
    for i in range(h):
        for j in range(w):
            _pixel_affinities(grey, i, j, affinities)
            total = affinities.sum()
            for o in range(9):
                weights[i, j, o] = affinities[o] / total
    return weights


@numba.njit(cache=True, error_model="numpy")
def _system(weights, values):
    """The kernel of :func:`colorization_system` (weights: :func:`_normalised_weights`; values:
    the sparse depth, 0 = unknown)."""
    h, w = values.shape
    stencil = np.zeros((h, w, 9))
    rhs = np.zeros((h + 2, w + 2))
    for i in range(h):
        for j in range(w):
            row = stencil[i, j]
            row[4] = 1.0
            if values[i, j] > 0:
                continue
            for o in range(9):
                if o == 4 or weights[i, j, o] == 0.0:
                    continue
                neighbour = values[i + o // 3 - 1, j + o % 3 - 1]
                if neighbour > 0:
                    rhs[i + 1, j + 1] += weights[i, j, o] * neighbour
                else:
                    row[o] = -weights[i, j, o]
    return stencil, rhs


#: The image's affinities (and Laplacian), for the units of one frame (:mod:`geosparse.memo`).
_FRAME = LastFrameCache()


def frame_weights(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 9) float64 normalised affinities w_rs of the (H, W, 3) uint8 image, computed once
    per image (the last image's are kept, ≈ 22 MB at 640×480)."""
    return _FRAME.get((rgb,), "weights", lambda: _normalised_weights(grey_level(rgb)))


def colorization_system(
    grey: np.ndarray, sparse_depth: np.ndarray, weights=None
) -> tuple[np.ndarray, np.ndarray]:
    """The system L_uu u = −L_uk k on the pixel grid, as a stencil for :mod:`.multigrid`.

    Parameters
    ----------
    grey : (H, W) float64 grey level in [0, 1].
    sparse_depth : (H, W) float32 metres, 0 = unknown.
    weights : (H, W, 9) float64, optional
        The normalised affinities of ``grey`` when already computed (:func:`frame_weights`).

    Returns
    -------
    stencil : (H, W, 9) float64: row r of L_uu (1 on the diagonal, −w_rs toward unknown
        neighbours, 0 toward known ones) at unknown pixels, the identity at known ones.
    rhs : (H + 2, W + 2) float64 with a zero border: −L_uk k = Σ_known s w_rs k_s at unknown
        pixels, 0 at known ones.
    """
    if weights is None:
        weights = _normalised_weights(np.ascontiguousarray(grey, dtype=np.float64))
    return _system(weights, np.ascontiguousarray(sparse_depth))


@register_backend("colorization")
@dataclass(frozen=True)
class ColorizationBackend:
    """Levin–Lischinski–Weiss colorization of the sparse depth, guided by the image's grey level.

    Options: ``solver`` = ``multigrid`` (default), ``direct`` or ``bicgstab``; ``tol`` (the
    iterative solvers stop when ‖b − L_uu u‖₂ ≤ tol·‖b‖₂, b = −L_uk k; default 1e-6);
    ``max_iter`` (their largest number of iterations, default 3000: V-cycles for
    ``multigrid``).

    Reproduces the sparse values exactly (they are hard constraints). Cost per 640×480 frame
    with 500 points on one thread: ≈ 0.6 s with ``multigrid`` (≈ 0.1 s at 304×228),
    8.5–12 s with ``direct`` (≈ 1 s at 304×228; the LU grows faster than linearly), 60–90 s
    with ``bicgstab``. Peak memory at 640×480: ≈ 170 MB for ``multigrid`` (the hierarchy and 31
    Krylov vectors), ≈ 1 GB for ``direct``. What depends on the image alone (its affinities,
    and the Laplacian for ``direct``/``bicgstab``) is computed once per image and kept for the
    last image seen (≈ 22 MB at 640×480; :func:`frame_weights`), so the units of a frame share it.
    """

    name = "colorization"
    solver: Literal["multigrid", "direct", "bicgstab"] = "multigrid"
    tol: Annotated[float, POSITIVE] = 1e-6
    max_iter: Annotated[int, Range(1)] = 3000

    def __post_init__(self):
        check_fields(self, "backend 'colorization'")

    def complete(self, rgb, sparse_depth, intrinsics=None) -> np.ndarray:
        rgb, sparse_depth = check_inputs(rgb, sparse_depth)
        if self.solver == "multigrid":
            return self._solve_multigrid(frame_weights(rgb), sparse_depth)
        known = sparse_depth.ravel() > 0
        values = sparse_depth.ravel().astype(np.float64)
        laplacian = _FRAME.get(
            (rgb,),
            "laplacian",
            lambda: sparse.identity(known.size, format="csr") - colorization_affinity(grey_level(rgb)),
        )
        rows = laplacian[~known]
        system = rows[:, ~known].tocsc()
        rhs = -(rows[:, known] @ values[known])
        if self.solver == "direct":
            unknown = splinalg.spsolve(system, rhs, permc_spec="COLAMD")
        else:
            unknown = self._solve_bicgstab(system, rhs, sparse_depth, known)
        dense = values.copy()
        dense[~known] = unknown
        return dense.reshape(sparse_depth.shape).astype(np.float32)

    def _solve_multigrid(self, weights: np.ndarray, sparse_depth: np.ndarray) -> np.ndarray:
        known = sparse_depth > 0
        stencil, rhs = _system(weights, sparse_depth)
        hierarchy = multigrid.build_hierarchy(stencil, known)
        shape = rhs.shape

        def apply(v):
            out = np.zeros(shape)
            multigrid.apply_stencil(stencil, v.reshape(shape), out)
            return out.ravel()

        def precondition(v):
            return multigrid.v_cycle(hierarchy, v.reshape(shape), np.zeros(shape)).ravel()

        # The linear fill (≈ 25 ms at 640×480) saves ≈ 3 of ≈ 25 V-cycles there over a start
        # from 0, though its residual is larger than ‖b‖: b lives next to the known pixels, the
        # fill's residual along all its seams.
        start = np.pad(np.where(known, 0.0, linear_fill(sparse_depth)), 1).astype(np.float64)
        result = multigrid.gmres(
            apply, precondition, rhs.ravel(), start.ravel(), self.tol, self.max_iter, GMRES_RESTART
        )
        if not result.converged:
            raise ConfigError(
                f"colorization multigrid GMRES reached a relative residual of {result.residual:.1e}, not "
                f"{self.tol:g}, in {result.iterations} iterations (max_iter={self.max_iter}); raise "
                "max_iter or tol, or use solver=direct (a residual that stopped falling before max_iter "
                "means a system that is close to singular, such as a region that the image cuts off "
                "from every sparse point, or a V-cycle that is a poor preconditioner for it)"
            )
        dense = result.x.reshape(shape)[1:-1, 1:-1]
        return np.where(known, sparse_depth, dense).astype(np.float32)

    def _solve_bicgstab(self, system, rhs, sparse_depth, known) -> np.ndarray:
        # Starting from the nearest-point completion saves iterations over starting from 0.
        _, (rr, cc) = ndimage.distance_transform_edt(sparse_depth <= 0, return_indices=True)
        start = sparse_depth[rr, cc].ravel()[~known].astype(np.float64)
        ilu = splinalg.spilu(system, drop_tol=1e-3, fill_factor=3)
        preconditioner = splinalg.LinearOperator(system.shape, ilu.solve)
        solution, info = splinalg.bicgstab(
            system, rhs, x0=start, rtol=self.tol, maxiter=self.max_iter, M=preconditioner
        )
        if info != 0:
            raise ConfigError(
                f"colorization BiCGSTAB did not converge (code {info}) in {self.max_iter} iterations; "
                "raise max_iter or use solver=direct"
            )
        return solution
