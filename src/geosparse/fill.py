"""Filling a sparse depth map by interpolation on the pixel grid: nearest and linear.

Array functions used by the ``nearest`` and ``linear`` completion backends
(:mod:`geosparse.completion.interpolation`) and by the learned model's inputs
(:mod:`geosparse.learn.inputs`).
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage
from scipy.spatial import Delaunay, QhullError

from .holes import SMALL_HOLE_CORNERS, fill_small_holes, hole_corners, label_holes

__all__ = ["nearest_fill", "linear_fill"]


def nearest_fill(sparse: np.ndarray) -> np.ndarray:
    """(H, W) float32: every pixel takes the value of its nearest positive pixel (Euclidean)."""
    _, (rows, cols) = ndimage.distance_transform_edt(sparse <= 0, return_indices=True)
    return sparse[rows, cols]


@numba.njit(cache=True, inline="always")
def _edge(ax, ay, bx, by, x, y):
    """Twice the signed area of (a, b, (x, y)): > 0 left of a→b (exact in int64)."""
    return (bx - ax) * (y - ay) - (by - ay) * (x - ax)


@numba.njit(cache=True, inline="always")
def _owns(ax, ay, bx, by, open_edge):
    """Whether the triangle on the left of a→b writes the pixels lying exactly on that edge:
    always on the hull or beside a flat triangle, else by the edge's direction, a rule that
    gives a shared edge (run b→a by the other triangle) to exactly one of its two triangles."""
    return open_edge or by > ay or (by == ay and bx < ax)


@numba.njit(cache=True, inline="always")
def _span(ax, ay, bx, by, owns, y, lo, hi):
    """Narrow the columns [lo, hi] of row y to those left of a→b (on it too if it owns it)."""
    dy, c = by - ay, (bx - ax) * (y - ay) + (by - ay) * ax  # edge value at column x: c − dy·x
    if dy == 0:
        return (lo, hi) if c > 0 or (c == 0 and owns) else (1, 0)
    if dy > 0:  # c − dy·x ≥ 0 (or > 0) ⇔ x ≤ c / dy
        return lo, min(hi, c // dy if owns else (c - 1) // dy)
    e = -dy  # c + e·x ≥ 0 (or > 0) ⇔ x ≥ −c / e
    return max(lo, -(c // e) if owns else -((c - 1) // e)), hi


@numba.njit(cache=True)
def _rasterise(simplices, neighbours, cols, rows, values, labels, target, out):
    """Write into ``out`` (H, W) float32 the barycentric blend of each triangle's corners at
    the pixels labelled ``target`` it covers; every pixel inside the hull is covered by exactly
    one triangle (vertices and pixels are integers, so the edge tests are exact)."""
    n = simplices.shape[0]
    area = np.empty(n, dtype=np.int64)
    for t in range(n):
        a, b, c = simplices[t, 0], simplices[t, 1], simplices[t, 2]
        area[t] = _edge(cols[a], rows[a], cols[b], rows[b], cols[c], rows[c])
    for t in range(n):
        if area[t] == 0:  # a flat triangle covers no pixel; its neighbours own their shared edges
            continue
        v = simplices[t].copy()
        across = neighbours[t].copy()  # across[k]: the triangle opposite vertex k
        if area[t] < 0:  # make the corners counter-clockwise (edges' left side inside)
            v[1], v[2] = v[2], v[1]
            across[1], across[2] = across[2], across[1]
        twice_area = abs(area[t])
        ax, ay, bx, by, cx, cy = cols[v[0]], rows[v[0]], cols[v[1]], rows[v[1]], cols[v[2]], rows[v[2]]
        za, zb, zc = values[v[0]], values[v[1]], values[v[2]]
        own_ab = _owns(ax, ay, bx, by, across[2] < 0 or area[across[2]] == 0)
        own_bc = _owns(bx, by, cx, cy, across[0] < 0 or area[across[0]] == 0)
        own_ca = _owns(cx, cy, ax, ay, across[1] < 0 or area[across[1]] == 0)
        x0, x1 = min(ax, bx, cx), max(ax, bx, cx)
        for y in range(min(ay, by, cy), max(ay, by, cy) + 1):
            lo, hi = _span(ax, ay, bx, by, own_ab, y, x0, x1)
            lo, hi = _span(bx, by, cx, cy, own_bc, y, lo, hi)
            lo, hi = _span(cx, cy, ax, ay, own_ca, y, lo, hi)
            for x in range(lo, hi + 1):
                if labels[y, x] != target:
                    continue
                wa = _edge(bx, by, cx, cy, x, y)
                wb = _edge(cx, cy, ax, ay, x, y)
                wc = twice_area - wa - wb
                out[y, x] = (wa * za + wb * zb + wc * zc) / twice_area


def linear_fill(sparse: np.ndarray, nearest: np.ndarray | None = None) -> np.ndarray:
    """(H, W) float32 barycentric interpolation over the Delaunay triangulation of the positive
    pixels; the nearest positive pixel outside their convex hull, or everywhere when fewer than
    three or all collinear. Positive pixels keep their values.

    Each hole (4-connected component of missing pixels) is filled from the Delaunay
    triangulation of the positive pixels 4-adjacent to it alone (:mod:`geosparse.holes` shows
    that its pixels get the triangles of all the positive pixels): with Qhull for holes of more
    than :data:`~geosparse.holes.SMALL_HOLE_CORNERS` such pixels, directly for the others.
    Where the triangulation is unique the result is that of scipy's ``LinearNDInterpolator``
    on all the positive pixels; with four or more co-circular corners, as on the pixel grid,
    every triangulation of them is Delaunay and the choice may differ (the first corner in raster
    order for the small holes, Qhull's for the large ones). Sparse input of more than 64 points (one
    hole, every point a corner) gets Qhull's triangulation of all the points, as
    ``LinearNDInterpolator`` does: the same result, ties included.
    ``nearest``, if given, is this map's :func:`nearest_fill` (saves recomputing it).
    """
    sparse = np.ascontiguousarray(sparse, dtype=np.float32)
    known = sparse > 0
    dense = nearest_fill(sparse) if nearest is None else np.array(nearest, dtype=np.float32)
    if known.all() or known.sum() < 3:
        return dense
    labels, count = label_holes(known)
    corner_start, corners = hole_corners(labels, count)
    values = sparse.ravel().astype(np.float64)
    w = sparse.shape[1]
    done = fill_small_holes(corner_start, corners, labels, values, SMALL_HOLE_CORNERS, dense)
    for k in np.flatnonzero(~done[1:]) + 1:
        flat = corners[corner_start[k] : corner_start[k + 1]]
        _fill_by_qhull(flat // w, flat % w, values[flat], labels, int(k), dense)
    return dense


def _fill_by_qhull(rows, cols, values, labels, target, out):
    """Rasterise Qhull's Delaunay triangulation of the corners (rows, cols) with their values
    onto the pixels of ``out`` labelled ``target`` (nothing when the corners are collinear)."""
    try:
        triangulation = Delaunay(np.column_stack([rows, cols]).astype(np.float64))
    except QhullError:  # all points on one line: no triangle to interpolate in
        return
    _rasterise(
        triangulation.simplices, triangulation.neighbors, cols.astype(np.int64), rows.astype(np.int64),
        values, labels, target, out,
    )  # fmt: skip
