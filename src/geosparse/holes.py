"""The holes of a depth map and the valid pixels that can be corners of their Delaunay triangles.

A *hole* is a 4-connected component of missing pixels. Which valid pixels can be a corner of a
Delaunay triangle (of all the valid pixels) that covers a pixel p of hole C? The triangle's
circumdisk holds p in its interior and no valid pixel there, and:

1. the lattice points inside an open disk and inside the image form a 4-connected set (each
   row's are an interval about the centre's column, nested between neighbouring rows), so they
   all lie in C;
2. a corner v has a 4-neighbour inside the disk, between v and p (with d = p − v in the
   quadrant of e1, e2 and n the disk's inward normal at v: if n·e1 < 0 the disk holds e2, as
   |d|² < 2r·n·d ≤ 2r·d2·n2; otherwise one of e1, e2 is inside, since |d|² ≥ d1 + d2), which
   by 1. is a pixel of C.

So the corners are among the valid pixels 4-adjacent to C, its *corners* here. Conversely a
Delaunay triangle of C's corners that covers a pixel of C has no valid pixel inside its circle
either (a path from that pixel to a valid one inside the disk would meet a corner of C first),
so the Delaunay triangles of each hole's corners give the holes' pixels the values of the
Delaunay triangles of all valid pixels, hole by hole — up to the choice between triangulations
where four or more corners are co-circular, as on the pixel grid.

:func:`hole_corners` groups the corners by hole; :func:`fill_small_holes` triangulates each
hole with few corners directly (by gift wrapping) and writes its pixels.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage

__all__ = ["label_holes", "hole_corners", "fill_small_holes", "SMALL_HOLE_CORNERS"]

#: Holes with at most this many corners are triangulated by :func:`fill_small_holes` (in O(m²)
#: for m corners, and an (m, m) table); larger ones by Qhull.
SMALL_HOLE_CORNERS = 64

_FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


def label_holes(known: np.ndarray) -> tuple[np.ndarray, int]:
    """((H, W) int32 labels, count): the 4-connected components of ``~known``, 1 … count, and 0
    at the known pixels."""
    labels, count = ndimage.label(~known, structure=_FOUR)
    return labels.astype(np.int32, copy=False), int(count)


@numba.njit(cache=True)
def _group(keys, count):
    """(start (count + 2,) int64, order): the positions of ``keys`` (values 0 … count) sorted by
    key, stably; the entries with key k are order[start[k]:start[k + 1]]."""
    start = np.zeros(count + 2, dtype=np.int64)
    for k in keys:
        start[k + 1] += 1
    for k in range(count + 1):
        start[k + 1] += start[k]
    fill = start[:-1].copy()
    order = np.empty(keys.size, dtype=np.int64)
    for i in range(keys.size):
        order[fill[keys[i]]] = i
        fill[keys[i]] += 1
    return start, order


@numba.njit(cache=True)
def _corner_pairs(labels):
    """(hole labels, flat pixel indices) of every (hole, valid pixel 4-adjacent to it) pair,
    each pair once, in raster order of the pixels."""
    h, w = labels.shape
    seen = np.empty(4, dtype=np.int32)
    n = 0
    for write in (False, True):  # count, then fill arrays of the right size
        if write:
            holes, pixels = np.empty(n, dtype=np.int32), np.empty(n, dtype=np.int64)
        else:
            holes, pixels = np.empty(0, dtype=np.int32), np.empty(0, dtype=np.int64)
        n = 0
        for i in range(h):
            for j in range(w):
                if labels[i, j] != 0:
                    continue
                m = 0
                for o in range(4):
                    ni, nj = i + (o == 1) - (o == 0), j + (o == 3) - (o == 2)
                    if not (0 <= ni < h and 0 <= nj < w) or labels[ni, nj] == 0:
                        continue
                    k = labels[ni, nj]
                    new = True
                    for s in range(m):
                        new = new and seen[s] != k
                    if new:
                        seen[m] = k
                        m += 1
                        if write:
                            holes[n], pixels[n] = k, i * w + j
                        n += 1
    return holes, pixels


def hole_corners(labels: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The corners of each hole, grouped.

    Parameters
    ----------
    labels : (H, W) int32
        :func:`label_holes`' labels.
    count : int
        Their number of holes.

    Returns
    -------
    corner_start : (count + 2,) int64
        Hole k's corners are ``corners[corner_start[k]:corner_start[k + 1]]`` (none for k = 0).
    corners : int64
        Flat pixel indices, each hole's in raster order.
    """
    holes, flat = _corner_pairs(labels)
    corner_start, order = _group(holes, count)
    return corner_start, flat[order]


@numba.njit(cache=True, inline="always")
def _orient(ax, ay, bx, by, cx, cy):
    """Twice the signed area of (a, b, c), exact in int64."""
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@numba.njit(cache=True, inline="always")
def _inside(x, y, a, b, c, d):
    """Whether point d lies strictly inside the circle through the counter-clockwise a, b, c
    (the sign of the lifted determinant, exact in int64 for coordinates below 2¹⁵)."""
    ax, ay, bx, by, cx, cy = x[a] - x[d], y[a] - y[d], x[b] - x[d], y[b] - y[d], x[c] - x[d], y[c] - y[d]
    la, lb, lc = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    return ax * (by * lc - lb * cy) - ay * (bx * lc - lb * cx) + la * (bx * cy - by * cx) > 0


@numba.njit(cache=True)
def _small_triangles(x, y):
    """(T, 3) int64 local indices, counter-clockwise: a Delaunay triangulation of the points
    (x, y) (of their convex hull; none when they are collinear).

    Grown from a hull edge (gift wrapping): each directed edge whose left side is open gets the
    point on its left whose circle with it holds no other point (one pass: the circles through
    the edge's ends are ordered), O(m²) for m points. Where several points tie (co-circular
    with the edge's ends, the corners of one Delaunay cell, a convex polygon) the first in
    raster order is taken; any of them splits the cell into smaller convex cells, so the
    triangles still tile the hull.
    """
    m = x.size
    out = np.empty((max(2 * m, 1), 3), dtype=np.int64)
    a = 0  # the lexicographically smallest point (x, then y) is on the hull
    for i in range(1, m):
        if x[i] < x[a] or (x[i] == x[a] and y[i] < y[a]):
            a = i
    b = -1  # its hull neighbour with every point on the left of a→b (the nearest if collinear)
    for i in range(m):
        if i == a:
            continue
        if b < 0:
            b = i
            continue
        o = _orient(x[a], y[a], x[b], y[b], x[i], y[i])
        closer = (x[i] - x[a]) ** 2 + (y[i] - y[a]) ** 2 < (x[b] - x[a]) ** 2 + (y[b] - y[a]) ** 2
        if o < 0 or (o == 0 and closer):
            b = i
    if b < 0:
        return out[:0]
    done = np.zeros((m, m), dtype=np.bool_)  # directed edges whose left side is filled
    stack = np.empty((6 * m + 2, 2), dtype=np.int64)
    stack[0, 0], stack[0, 1] = a, b
    top, t = 1, 0
    while top > 0:
        top -= 1
        p, q = stack[top, 0], stack[top, 1]
        if done[p, q]:
            continue
        c = -1
        for d in range(m):
            if _orient(x[p], y[p], x[q], y[q], x[d], y[d]) > 0 and (c < 0 or _inside(x, y, p, q, c, d)):
                c = d
        done[p, q] = True
        if c < 0 or t == out.shape[0]:  # a hull edge
            continue
        out[t, 0], out[t, 1], out[t, 2] = p, q, c
        t += 1
        done[q, c] = done[c, p] = True
        for e0, e1 in ((c, q), (p, c)):
            if not done[e0, e1] and top < stack.shape[0]:
                stack[top, 0], stack[top, 1] = e0, e1
                top += 1
    return out[:t]


@numba.njit(cache=True)
def fill_small_holes(corner_start, corners, labels, values, limit, out):
    """Write into ``out`` (H, W) float32 the Delaunay interpolation at the pixels of every hole
    with 3 … ``limit`` corners; a pixel outside its corners' hull keeps its value in ``out``.

    Parameters
    ----------
    corner_start, corners : int64 arrays
        :func:`hole_corners`' grouping of the corners.
    labels : (H, W) int32
        :func:`label_holes`' labels.
    values : (H·W,) float64
        The depth of every pixel (read at the corners).
    limit : int
        The largest number of corners of a hole filled here.

    Returns
    -------
    (count + 1,) bool
        Which holes were filled here.
    """
    count = corner_start.size - 2
    width = labels.shape[1]
    done = np.zeros(count + 1, dtype=np.bool_)
    for k in range(1, count + 1):
        lo, hi = corner_start[k], corner_start[k + 1]
        if hi - lo > limit:
            continue
        done[k] = True
        if hi - lo < 3:
            continue
        x, y = corners[lo:hi] % width, corners[lo:hi] // width
        triangles = _small_triangles(x, y)
        for t in range(triangles.shape[0]):
            a, b, c = triangles[t, 0], triangles[t, 1], triangles[t, 2]
            za, zb, zc = values[corners[lo + a]], values[corners[lo + b]], values[corners[lo + c]]
            twice_area = _orient(x[a], y[a], x[b], y[b], x[c], y[c])
            for py in range(min(y[a], y[b], y[c]), max(y[a], y[b], y[c]) + 1):
                for px in range(min(x[a], x[b], x[c]), max(x[a], x[b], x[c]) + 1):
                    if labels[py, px] != k:
                        continue
                    wa = _orient(x[b], y[b], x[c], y[c], px, py)
                    wb = _orient(x[c], y[c], x[a], y[a], px, py)
                    wc = twice_area - wa - wb
                    if wa >= 0 and wb >= 0 and wc >= 0:  # closed: a pixel on a shared edge gets
                        out[py, px] = (wa * za + wb * zb + wc * zc) / twice_area  # the same blend twice
    return done
