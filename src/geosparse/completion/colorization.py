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

The system is not symmetric (W is row-normalised), so plain conjugate gradients do not apply;
the iterative solver is its non-symmetric relative BiCGSTAB with an incomplete-LU
preconditioner. Measured at 640×480 with 500 points (shared 2-core CPU; TUM frame and the
synthetic scene of ``benchmarks/bench_completion.py``): direct sparse LU (SuperLU, COLAMD
ordering) 8.4–8.5 s; ILU(drop 1e-3) + BiCGSTAB to 1e-6 59–91 s (7–11× slower; on TUM 2.7 s of
it the ILU, 302 iterations). The direct solve is the default. (The least-squares variant
min ‖L x‖², which is symmetric positive-definite and would allow CG, has a 5×5 stencil and its
direct solve took 49 s, so it is not offered.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import linalg as splinalg

from ..errors import ConfigError
from ..options import POSITIVE, Range, check_fields
from .registry import check_inputs, register_backend

__all__ = ["ColorizationBackend", "colorization_affinity", "grey_level"]

#: Floor of the affinity scale c_r (grey levels in [0, 1]), as in NYU's code.
MIN_SCALE = 2e-6
#: c_r is this factor times the window's intensity variance, as in NYU's code.
VARIANCE_FACTOR = 0.6
#: Smallest weight of the most similar neighbour, as in NYU's code.
MIN_BEST_WEIGHT = 0.01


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


@register_backend("colorization")
@dataclass(frozen=True)
class ColorizationBackend:
    """Levin–Lischinski–Weiss colorization of the sparse depth, guided by the image's grey level.

    Options: ``solver`` = ``direct`` (default) or ``bicgstab``; ``tol`` (relative residual of
    BiCGSTAB, default 1e-6); ``max_iter`` (BiCGSTAB, default 3000).

    Reproduces the sparse values exactly (they are hard constraints). Cost per 640×480 frame:
    ≈ 8.5 s with ``direct`` (≈ 1.1 s at 304×228; the LU grows faster than linearly), 60–90 s
    with ``bicgstab``; memory a few hundred MB for the LU factors at 640×480.
    """

    name = "colorization"
    solver: Literal["direct", "bicgstab"] = "direct"
    tol: Annotated[float, POSITIVE] = 1e-6
    max_iter: Annotated[int, Range(1)] = 3000

    def __post_init__(self):
        check_fields(self, "backend 'colorization'")

    def complete(self, rgb, sparse_depth, intrinsics=None) -> np.ndarray:
        rgb, sparse_depth = check_inputs(rgb, sparse_depth)
        known = sparse_depth.ravel() > 0
        values = sparse_depth.ravel().astype(np.float64)
        laplacian = sparse.identity(known.size, format="csr") - colorization_affinity(grey_level(rgb))
        rows = laplacian[~known]
        system = rows[:, ~known].tocsc()
        rhs = -(rows[:, known] @ values[known])
        if self.solver == "direct":
            unknown = splinalg.spsolve(system, rhs, permc_spec="COLAMD")
        else:
            unknown = self._solve_iteratively(system, rhs, sparse_depth, known)
        dense = values.copy()
        dense[~known] = unknown
        return dense.reshape(sparse_depth.shape).astype(np.float32)

    def _solve_iteratively(self, system, rhs, sparse_depth, known) -> np.ndarray:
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
