"""Multigrid on the pixel grid for 9-point stencils, as the preconditioner of a restarted GMRES.

A linear system whose row (i, j) couples pixel (i, j) to its 3×3 neighbours is stored as its
*stencil*: ``stencil[i, j, o]`` is the coefficient of pixel (i + di, j + dj) with
``o = 3·(di + 1) + (dj + 1)`` (o = 4 the diagonal); coefficients that would reach outside the
image are 0. *Fixed* pixels are Dirichlet pixels: their row is the identity and no other row
couples to them, so a correction there stays 0.

The hierarchy is a black-box multigrid after Dendy (1982; 1983 for non-symmetric operators):

- coarse pixels are the fine pixels (2I, 2J); the interpolation P of every other pixel comes
  from its own row of the operator A (collapsed onto the line of its two coarse neighbours, or,
  at the centre of a coarse cell, the whole row through the already interpolated neighbours),
  so it follows the strong couplings instead of the geometry: an image edge, across which the
  couplings are weak, is not interpolated across. The weights are those of the row with its
  diagonal raised, where it is smaller, to the sum of the magnitudes of its off-diagonals (of
  the collapsed row, for a pixel on a coarse line): with non-positive off-diagonals they are
  then non-negative and sum to at most 1, whatever the row sum (:func:`_interpolation`);
- the restriction R is the same construction on Aᵀ (for a non-symmetric A, Pᵀ is the poorer
  restriction: on the 304×228 colorization system of the TUM frame GMRES needed 17 V-cycles to
  a relative residual of 1e-6 with R = Pᵀ, 12 with R from Aᵀ). The bound on the weights is for
  R: a row of Aᵀ is a column of A, and the column sums 1 − Σ_r w_rs of the colorization system
  are negative at about half the pixels of a textured image. Collapsed, such a row can cancel
  its own diagonal: a pixel on which the neighbour above leans almost entirely (w ≈ 1, that
  neighbour's most similar pixel) has a horizontally collapsed diagonal of 0.003 (1 − 0.996 −
  0.001) next to an off-diagonal of −0.79: a weight of 276. Divided by the bare diagonal, the restriction
  weights reached 10²–10⁴ (1.45e4 on the TUM frame at 304×228), the coarse rows lost their
  diagonal dominance and coarse diagonals turned negative; mostly GMRES made up for it, but on
  5 of 108 synthetic sensor-protocol units (320×240) the V-cycle, iterated on its own,
  diverged (by 1e116 in 5 cycles on one) and GMRES stagnated at relative residuals of
  0.01–0.8. (The rows of A keep row sums ≥ 0 on the finest level, where the bound leaves P as
  it was.);
- the coarse operator is RAP, a 9-point stencil again, with its positive off-diagonal entries
  moved onto the diagonal (row sums kept), so that every level keeps the non-positive
  off-diagonals of the finest one and the interpolation weights of the next stay non-negative
  (Galerkin products of a non-symmetric M-matrix need not be M-matrices: without this the
  weights reached −7 and +8 two levels down, a coarse diagonal turned negative and the V-cycle,
  iterated on its own, diverged);
- the smoother is the ILU(0) factorisation of the level's stencil in raster order, one step
  before the coarse correction (from 0) and one after. Point Gauss–Seidel (forward, then
  backward) needed 1.5–3× the V-cycles: the colorization couplings are strongly one-way at
  image edges, and an incomplete factorisation carries information along a whole sweep;
- the coarsest grid (≤ :data:`COARSEST` pixels) is solved with a dense pseudo-inverse.

A V-cycle is a fixed linear map of its right-hand side (no Krylov step inside), so it can
right-precondition GMRES (:func:`gmres`).

All vectors are (H + 2, W + 2) float64 arrays whose one-pixel border is 0, so that the stencil
loops need no bounds checks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

__all__ = [
    "Hierarchy",
    "residual",
    "ilu_solve",
    "dense_matrix",
    "build_hierarchy",
    "v_cycle",
    "apply_stencil",
    "transposed",
    "incomplete_lu",
    "gmres",
    "GmresResult",
]

#: The coarsening stops at a grid of at most this many pixels, which is solved densely.
COARSEST = 256
#: GMRES gives up after a restart cycle that left more than this fraction of its residual.
STAGNATION = 0.99
#: An ILU pivot below this fraction of its row's diagonal is replaced by the diagonal.
PIVOT_FLOOR = 1e-10
# error_model="numpy": no zero-division checks in the loops (the guards are explicit).
_JIT: dict[str, Any] = dict(cache=True, error_model="numpy", fastmath={"contract"})


@numba.njit(**_JIT)
def apply_stencil(stencil, x, out):
    """out = A·x for the (H, W, 9) stencil A; x, out (H + 2, W + 2) float64, border 0."""
    h, w = stencil.shape[0], stencil.shape[1]
    for i in range(h):
        for j in range(w):
            s = stencil[i, j]
            out[i + 1, j + 1] = (
                s[0] * x[i, j] + s[1] * x[i, j + 1] + s[2] * x[i, j + 2]
                + s[3] * x[i + 1, j] + s[4] * x[i + 1, j + 1] + s[5] * x[i + 1, j + 2]
                + s[6] * x[i + 2, j] + s[7] * x[i + 2, j + 1] + s[8] * x[i + 2, j + 2]
            )  # fmt: skip


@numba.njit(**_JIT)
def residual(stencil, x, b, out):
    """out = b − A·x (all (H + 2, W + 2), border 0)."""
    h, w = stencil.shape[0], stencil.shape[1]
    for i in range(h):
        for j in range(w):
            s = stencil[i, j]
            out[i + 1, j + 1] = b[i + 1, j + 1] - (
                s[0] * x[i, j] + s[1] * x[i, j + 1] + s[2] * x[i, j + 2]
                + s[3] * x[i + 1, j] + s[4] * x[i + 1, j + 1] + s[5] * x[i + 1, j + 2]
                + s[6] * x[i + 2, j] + s[7] * x[i + 2, j + 1] + s[8] * x[i + 2, j + 2]
            )  # fmt: skip


def _ilu_updates() -> np.ndarray:
    """(4, 4, 2) int64: for each earlier neighbour o (0..3) the (p, q) pairs by which ILU(0)
    updates a row: the neighbour's upper entry p lands on the row's entry q > o; (−1, −1) pads."""
    table = np.full((4, 4, 2), -1, dtype=np.int64)
    for o in range(4):
        pairs = []
        for p in range(5, 9):
            di, dj = o // 3 + p // 3 - 2, o % 3 + p % 3 - 2
            q = 3 * di + dj + 4
            if -1 <= di <= 1 and -1 <= dj <= 1 and q > o:
                pairs.append((p, q))
        table[o, : len(pairs)] = pairs
    return table


_ILU_UPDATES = _ilu_updates()


@numba.njit(**_JIT)
def _incomplete_lu(stencil, updates):
    """The kernel of :func:`incomplete_lu`; ``updates`` is :data:`_ILU_UPDATES`."""
    h, w = stencil.shape[0], stencil.shape[1]
    lower = np.zeros((h, w, 4), dtype=np.float32)
    upper = np.zeros((h, w, 5), dtype=np.float32)
    # the factored rows of the pixel row above and of this one, in float64
    previous, current = np.zeros((w, 9)), np.zeros((w, 9))
    for i in range(h):
        for j in range(w):
            a = current[j]
            a[:] = stencil[i, j]
            for o in range(4):  # the neighbours earlier in raster order, in that order
                if a[o] == 0.0:
                    continue
                nj = j + o % 3 - 1
                u = previous[nj] if o < 3 else current[nj]
                a[o] /= u[4]
                for t in range(4):
                    p, q = updates[o, t, 0], updates[o, t, 1]
                    if p < 0:
                        break
                    a[q] -= a[o] * u[p]
            if not a[4] > PIVOT_FLOOR * abs(stencil[i, j, 4]):
                a[4] = abs(stencil[i, j, 4]) if stencil[i, j, 4] != 0.0 else 1.0
            for o in range(4):
                lower[i, j, o] = a[o]
            upper[i, j, 0] = 1.0 / a[4]
            for o in range(5, 9):
                upper[i, j, o - 4] = a[o]
        previous, current = current, previous
    return lower, upper


def incomplete_lu(stencil: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ILU(0) of the (H, W, 9) float64 stencil in raster order: (H, W, 4) float32 multipliers of
    the unit lower factor (o = 0..3) and (H, W, 5) float32 upper factor (1 / diagonal, then
    o = 5..8). Computed in float64; stored in float32, which is ample for a smoother and halves
    the memory the solves stream through."""
    return _incomplete_lu(np.ascontiguousarray(stencil, dtype=np.float64), _ILU_UPDATES)


@numba.njit(**_JIT)
def ilu_solve(lower, upper, r, out):
    """out = (LU)⁻¹·r for the factors of :func:`incomplete_lu` (padded arrays; out may be r)."""
    h, w = lower.shape[0], lower.shape[1]
    for i in range(h):  # L·y = r, L unit lower
        for j in range(w):
            f = lower[i, j]
            out[i + 1, j + 1] = r[i + 1, j + 1] - (
                f[0] * out[i, j] + f[1] * out[i, j + 1] + f[2] * out[i, j + 2] + f[3] * out[i + 1, j]
            )
    for i in range(h - 1, -1, -1):  # U·z = y
        for j in range(w - 1, -1, -1):
            f = upper[i, j]
            out[i + 1, j + 1] = (
                out[i + 1, j + 1] - f[1] * out[i + 1, j + 2]
                - f[2] * out[i + 2, j] - f[3] * out[i + 2, j + 1] - f[4] * out[i + 2, j + 2]
            ) * f[0]  # fmt: skip


@numba.njit(**_JIT)
def _post_smooth(stencil, lower, upper, b, x, scratch):
    """x += (LU)⁻¹(b − A·x), the residual computed inside the forward substitution (one pass
    over the arrays fewer); scratch (H + 2, W + 2) with a zero border."""
    h, w = stencil.shape[0], stencil.shape[1]
    for i in range(h):
        for j in range(w):
            s = stencil[i, j]
            f = lower[i, j]
            residual = b[i + 1, j + 1] - (
                s[0] * x[i, j] + s[1] * x[i, j + 1] + s[2] * x[i, j + 2]
                + s[3] * x[i + 1, j] + s[4] * x[i + 1, j + 1] + s[5] * x[i + 1, j + 2]
                + s[6] * x[i + 2, j] + s[7] * x[i + 2, j + 1] + s[8] * x[i + 2, j + 2]
            )  # fmt: skip
            scratch[i + 1, j + 1] = residual - (
                f[0] * scratch[i, j]
                + f[1] * scratch[i, j + 1]
                + f[2] * scratch[i, j + 2]
                + f[3] * scratch[i + 1, j]
            )
    for i in range(h - 1, -1, -1):
        for j in range(w - 1, -1, -1):
            f = upper[i, j]
            scratch[i + 1, j + 1] = (
                scratch[i + 1, j + 1] - f[1] * scratch[i + 1, j + 2]
                - f[2] * scratch[i + 2, j] - f[3] * scratch[i + 2, j + 1] - f[4] * scratch[i + 2, j + 2]
            ) * f[0]  # fmt: skip
            x[i + 1, j + 1] += scratch[i + 1, j + 1]


@numba.njit(**_JIT)
def _collapsed_weights(first, middle, last):
    """Interpolation weights −first/d, −last/d of a row collapsed onto a line, d the collapsed
    diagonal raised to at least −(first + last), so that (first, last ≤ 0) the weights are
    non-negative and sum to at most 1; 0, 0 where d is not positive (no usable coupling)."""
    middle = max(middle, -(first + last))
    if middle > 1e-300:
        return -first / middle, -last / middle
    return 0.0, 0.0


@numba.njit(**_JIT)
def _interpolation(stencil, fixed, coarse_fixed):
    """(H, W, 4) float64 weights of each fine pixel on its coarse corners (I, J), (I, J + 1),
    (I + 1, J), (I + 1, J + 1), I = i // 2, J = j // 2; 0 toward fixed or absent corners.

    Each row's diagonal counts as at least the sum of the magnitudes of its off-diagonals (its
    collapsed ones on the coarse lines), so that for a stencil with non-positive off-diagonals
    every pixel's weights are ≥ 0 and sum to ≤ 1, also where its row sum is negative (a row of
    Aᵀ; the module docstring says why that matters)."""
    h, w = stencil.shape[0], stencil.shape[1]
    hc, wc = coarse_fixed.shape
    weights = np.zeros((h, w, 4))
    # The pixels on the lines of the coarse grid first: the cell centres interpolate through them.
    for i in range(h):
        for j in range(w):
            if fixed[i, j]:
                continue
            s = stencil[i, j]
            if i % 2 == 0 and j % 2 == 0:
                weights[i, j, 0] = 1.0
            elif j % 2 == 0:  # between (I, J) and (I + 1, J): collapse the row's columns
                up, down = _collapsed_weights(s[0] + s[1] + s[2], s[3] + s[4] + s[5], s[6] + s[7] + s[8])
                weights[i, j, 0], weights[i, j, 2] = up, down
            elif i % 2 == 0:  # between (I, J) and (I, J + 1): collapse the row's rows
                left, right = _collapsed_weights(s[0] + s[3] + s[6], s[1] + s[4] + s[7], s[2] + s[5] + s[8])
                weights[i, j, 0], weights[i, j, 1] = left, right
    for i in range(1, h, 2):
        for j in range(1, w, 2):
            s = stencil[i, j]
            if fixed[i, j] or s[4] <= 0.0:
                continue
            # the neighbours' weights sum to ≤ 1, so with this diagonal so do the centre's
            diagonal = max(s[4], -(s[0] + s[1] + s[2] + s[3] + s[5] + s[6] + s[7] + s[8]))
            for c in range(4):
                total = 0.0
                for o in range(9):
                    ni, nj = i + o // 3 - 1, j + o % 3 - 1
                    if o == 4 or s[o] == 0.0 or ni >= h or nj >= w:
                        continue
                    # corner c of (i, j) as a corner of the neighbour, whose cell may be the next one
                    nci, ncj = c // 2 - (ni // 2 - i // 2), c % 2 - (nj // 2 - j // 2)
                    if 0 <= nci <= 1 and 0 <= ncj <= 1:
                        total += s[o] * weights[ni, nj, 2 * nci + ncj]
                weights[i, j, c] = -total / diagonal
    for i in range(h):
        for j in range(w):
            for c in range(4):
                ci, cj = i // 2 + c // 2, j // 2 + c % 2
                if ci >= hc or cj >= wc or coarse_fixed[ci, cj]:
                    weights[i, j, c] = 0.0
    return weights


@numba.njit(**_JIT)
def _coarse_operator(stencil, interpolation, restriction, coarse_fixed):
    """The (Hc, Wc, 9) stencil of R·A·P with its positive off-diagonals lumped onto the diagonal;
    rows of fixed coarse pixels are the identity."""
    h, w = stencil.shape[0], stencil.shape[1]
    hc, wc = coarse_fixed.shape
    coarse = np.zeros((hc, wc, 9))
    # Row (i, j) of A·P reaches the coarse rows and columns I − 1 .. I + 2, J − 1 .. J + 2.
    product = np.zeros((4, 4))
    for i in range(h):
        for j in range(w):
            ci, cj = i // 2, j // 2
            product[:] = 0.0
            for o in range(9):
                a = stencil[i, j, o]
                if a == 0.0:
                    continue
                gi, gj = i + o // 3 - 1, j + o % 3 - 1
                for c in range(4):
                    product[gi // 2 + c // 2 - ci + 1, gj // 2 + c % 2 - cj + 1] += (
                        a * interpolation[gi, gj, c]
                    )
            for c in range(4):
                p = restriction[i, j, c]
                if p == 0.0:
                    continue
                # the coarse row (ci + c // 2, cj + c % 2), its 3×3 columns from the product
                for o in range(9):
                    coarse[ci + c // 2, cj + c % 2, o] += p * product[c // 2 + o // 3, c % 2 + o % 3]
    for i in range(hc):
        for j in range(wc):
            row = coarse[i, j]
            if coarse_fixed[i, j]:
                row[:] = 0.0
                row[4] = 1.0
                continue
            for o in range(9):
                if o != 4 and row[o] > 0.0:
                    row[4] += row[o]
                    row[o] = 0.0
    return coarse


@numba.njit(**_JIT)
def _restrict_residual(stencil, x, b, weights, coarse):
    """coarse = R·(b − A·x), R the restriction weights on each fine pixel's coarse corners
    (padded arrays; coarse is overwritten; the fine residual is never stored)."""
    h, w = stencil.shape[0], stencil.shape[1]
    coarse[:] = 0.0
    for i in range(h):
        for j in range(w):
            s = stencil[i, j]
            value = b[i + 1, j + 1] - (
                s[0] * x[i, j] + s[1] * x[i, j + 1] + s[2] * x[i, j + 2]
                + s[3] * x[i + 1, j] + s[4] * x[i + 1, j + 1] + s[5] * x[i + 1, j + 2]
                + s[6] * x[i + 2, j] + s[7] * x[i + 2, j + 1] + s[8] * x[i + 2, j + 2]
            )  # fmt: skip
            ci, cj = i // 2 + 1, j // 2 + 1
            coarse[ci, cj] += weights[i, j, 0] * value
            coarse[ci, cj + 1] += weights[i, j, 1] * value
            coarse[ci + 1, cj] += weights[i, j, 2] * value
            coarse[ci + 1, cj + 1] += weights[i, j, 3] * value


@numba.njit(**_JIT)
def _prolong_add(weights, coarse, x):
    """x += P·coarse (padded arrays)."""
    h, w = weights.shape[0], weights.shape[1]
    for i in range(h):
        for j in range(w):
            ci, cj = i // 2 + 1, j // 2 + 1
            x[i + 1, j + 1] += (
                weights[i, j, 0] * coarse[ci, cj] + weights[i, j, 1] * coarse[ci, cj + 1]
                + weights[i, j, 2] * coarse[ci + 1, cj] + weights[i, j, 3] * coarse[ci + 1, cj + 1]
            )  # fmt: skip


@numba.njit(**_JIT)
def transposed(stencil):
    """The (H, W, 9) stencil of Aᵀ: (Aᵀ)[r, r + o] = A[r + o, r] (0 outside the image)."""
    h, w = stencil.shape[0], stencil.shape[1]
    out = np.zeros_like(stencil)
    for i in range(h):
        for j in range(w):
            for o in range(9):
                ni, nj = i + o // 3 - 1, j + o % 3 - 1
                if 0 <= ni < h and 0 <= nj < w:
                    out[i, j, o] = stencil[ni, nj, 8 - o]
    return out


def dense_matrix(stencil: np.ndarray) -> np.ndarray:
    """(H·W, H·W) float64 matrix of an (H, W, 9) stencil, pixels in raster order."""
    h, w = stencil.shape[:2]
    matrix = np.zeros((h * w, h * w))
    rows, cols = np.mgrid[0:h, 0:w]
    for o in range(9):
        nr, nc = rows + o // 3 - 1, cols + o % 3 - 1
        ok = (nr >= 0) & (nr < h) & (nc >= 0) & (nc < w) & (stencil[..., o] != 0)
        matrix[(rows * w + cols)[ok], (nr * w + nc)[ok]] += stencil[..., o][ok]
    return matrix


@dataclass
class Hierarchy:
    """The levels of a multigrid, finest first.

    stencils : (H_l, W_l, 9) float64 operator of each level.
    smoothing_stencils : the same in float32, for the residuals inside the V-cycle.
    factors : (H_l, W_l, 9) float64 ILU(0) factors of each level but the coarsest.
    interpolations, restrictions : (H_l, W_l, 4) float64 weights between level l and l + 1.
    coarsest_inverse : dense pseudo-inverse of the coarsest operator.
    work : per-level scratch vectors (solution, right-hand side, residual), (H_l + 2, W_l + 2).
    """

    stencils: list
    smoothing_stencils: list
    factors: list
    interpolations: list
    restrictions: list
    coarsest_inverse: np.ndarray
    work: list = field(default_factory=list)

    @property
    def levels(self) -> int:
        return len(self.stencils)


def build_hierarchy(stencil: np.ndarray, fixed: np.ndarray) -> Hierarchy:
    """Multigrid levels of the (H, W, 9) float64 stencil with (H, W) bool Dirichlet pixels.

    ``stencil`` must have identity rows at the fixed pixels and no coupling to them.
    """
    stencils = [np.ascontiguousarray(stencil, dtype=np.float64)]
    interpolations, restrictions = [], []
    while fixed.size > COARSEST:  # a dimension of 1 stays 1, the other still halves
        coarse_fixed = np.ascontiguousarray(fixed[::2, ::2])
        interpolations.append(_interpolation(stencils[-1], fixed, coarse_fixed))
        restrictions.append(_interpolation(transposed(stencils[-1]), fixed, coarse_fixed))
        stencils.append(_coarse_operator(stencils[-1], interpolations[-1], restrictions[-1], coarse_fixed))
        fixed = coarse_fixed
    factors = [incomplete_lu(s) for s in stencils[:-1]]
    # the V-cycle is only a preconditioner: float32 operators halve the memory it streams
    smoothing = [s.astype(np.float32) for s in stencils]
    work = [[np.zeros((s.shape[0] + 2, s.shape[1] + 2)) for _ in range(3)] for s in stencils]
    inverse = np.linalg.pinv(dense_matrix(stencils[-1]))
    return Hierarchy(stencils, smoothing, factors, interpolations, restrictions, inverse, work)


def v_cycle(hierarchy: Hierarchy, b: np.ndarray, out: np.ndarray, level: int = 0) -> np.ndarray:
    """One V-cycle from 0 on A_level·x = b, into ``out``; b, out (H + 2, W + 2) float64, border
    0 (``out`` must not be b)."""
    stencil = hierarchy.smoothing_stencils[level]
    if level == hierarchy.levels - 1:
        h, w = stencil.shape[:2]
        out[1:-1, 1:-1] = (hierarchy.coarsest_inverse @ b[1:-1, 1:-1].ravel()).reshape(h, w)
        return out
    residual = hierarchy.work[level][2]
    coarse_x, coarse_b, _ = hierarchy.work[level + 1]
    lu = hierarchy.factors[level]
    ilu_solve(*lu, b, out)  # pre-smoothing from 0
    _restrict_residual(stencil, out, b, hierarchy.restrictions[level], coarse_b)
    v_cycle(hierarchy, coarse_b, coarse_x, level + 1)
    _prolong_add(hierarchy.interpolations[level], coarse_x, out)
    _post_smooth(stencil, *lu, b, out, residual)
    return out


@dataclass(frozen=True)
class GmresResult:
    """x: the solution (shape of b); iterations: preconditioned steps taken; residual: the final
    ‖b − A·x‖₂ / ‖b‖₂ computed from x (not the recurrence); converged: residual ≤ tol."""

    x: np.ndarray
    iterations: int
    residual: float
    converged: bool


def gmres(
    apply: Callable[[np.ndarray], np.ndarray],
    precondition: Callable[[np.ndarray], np.ndarray],
    b: np.ndarray,
    x0: np.ndarray,
    tol: float,
    max_iter: int,
    restart: int = 30,
) -> GmresResult:
    """Right-preconditioned restarted GMRES(restart) on A·x = b, for float64 vectors (N,).

    ``apply(v)`` and ``precondition(v)`` return new (N,) arrays. Stops when
    ‖b − A·x‖₂ ≤ tol·‖b‖₂ on the explicit residual, computed at every restart and when the
    Arnoldi estimate says the tolerance is met; or, not converged, after ``max_iter``
    preconditioned steps or after a restart cycle that left more than :data:`STAGNATION` of
    the residual it started from.
    """
    b_norm = float(np.linalg.norm(b))
    if b_norm == 0.0:
        return GmresResult(np.zeros_like(b), 0, 0.0, True)
    x, steps = x0.astype(np.float64, copy=True), 0
    basis = np.empty((restart + 1, b.size))
    previous = np.inf
    while True:
        r = b - apply(x)
        relative = float(np.linalg.norm(r)) / b_norm
        # a cycle that gained less than STAGNATION: a (numerically) singular system, or a
        # preconditioner that does not fit it; more cycles would not help
        if relative <= tol or steps >= max_iter or relative > STAGNATION * previous:
            return GmresResult(x, steps, relative, relative <= tol)
        previous = relative
        taken, correction = _arnoldi_cycle(
            apply, precondition, r, tol * b_norm, min(restart, max_iter - steps), basis
        )
        steps += taken
        x += correction


def _arnoldi_cycle(apply, precondition, r, target, m, basis):
    """One GMRES cycle of at most m steps from residual r: (steps, correction M·V·y).

    Classical Gram–Schmidt (two matrix–vector products with the basis instead of 2k vector
    operations), repeated where it cancelled more than half of the vector."""
    beta = float(np.linalg.norm(r))
    basis[0] = r / beta
    hessenberg = np.zeros((m + 1, m))
    cosines, sines, g = np.zeros(m), np.zeros(m), np.zeros(m + 1)
    g[0] = beta
    steps = 0
    for k in range(m):
        v = apply(precondition(basis[k]))
        done = basis[: k + 1]
        before = float(np.linalg.norm(v))
        coefficients = done @ v
        v -= coefficients @ done
        next_norm = float(np.linalg.norm(v))
        if next_norm < 0.5 * before:  # cancellation: orthogonalise once more ("twice is enough")
            again = done @ v
            v -= again @ done
            coefficients += again
            next_norm = float(np.linalg.norm(v))
        hessenberg[: k + 1, k] = coefficients
        hessenberg[k + 1, k] = next_norm
        for i in range(k):  # the earlier Givens rotations, then the one that zeroes h[k+1, k]
            hessenberg[i, k], hessenberg[i + 1, k] = (
                cosines[i] * hessenberg[i, k] + sines[i] * hessenberg[i + 1, k],
                -sines[i] * hessenberg[i, k] + cosines[i] * hessenberg[i + 1, k],
            )
        norm = np.hypot(hessenberg[k, k], hessenberg[k + 1, k])
        if norm == 0.0:  # A·M singular on this Krylov space: keep what is solved so far
            break
        cosines[k], sines[k] = hessenberg[k, k] / norm, hessenberg[k + 1, k] / norm
        hessenberg[k, k], hessenberg[k + 1, k] = norm, 0.0
        g[k], g[k + 1] = cosines[k] * g[k], -sines[k] * g[k]
        steps = k + 1
        if abs(g[k + 1]) <= target or next_norm == 0.0:
            break
        basis[k + 1] = v / next_norm
    if steps == 0:
        return 1, np.zeros_like(r)
    y = np.linalg.solve(np.triu(hessenberg[:steps, :steps]), g[:steps])
    return steps, precondition(basis[:steps].T @ y)
