"""Window-mode normals of a whole frame: the moments of each pixel's k×k window by running sums.

The ten moments of each column's k rows are kept as running sums (a row enters, the row k
above leaves), in float64 about a reference point near the data; the k×k sums of a row add k
of those columns, and a chunk of pixels at a time is solved by :func:`.pca.solve_chunk`.
"""

from __future__ import annotations

import numba
import numpy as np

from .pca import (
    CHUNK,
    JIT,
    SCRATCH32_ROWS,
    SCRATCH_ROWS,
    load_points,
    point_moments,
    solve_chunk,
    store_chunk,
    store_points,
)

__all__ = ["window_band", "window_bands"]


@numba.njit(**JIT)
def _update_columns(depth, xn, yn, ref, entering, leaving, half, columns):
    """Add the moments of row ``entering`` to the column sums and subtract those of row
    ``leaving`` (either −1: none). Column u is ``columns[:, u + half]``; the h columns on
    either side stay 0."""
    w_in = 1.0 if entering >= 0 else 0.0
    w_out = -1.0 if leaving >= 0 else 0.0
    r_in, r_out = max(entering, 0), max(leaving, 0)
    y_in, y_out = yn[r_in], yn[r_out]
    z_in, z_out = depth[r_in], depth[r_out]
    # numba wraps negative indices around; an offset the compiler knows is ≥ 0 keeps that
    # select, which would turn the vectorised loads and stores into gathers, out of the loop
    offset = max(half, 0)
    for u in range(depth.shape[1]):
        m0, m1, m2, m3, m4, m5, m6, m7, m8, m9 = point_moments(z_in[u], xn[u], y_in, ref, w_in)
        o0, o1, o2, o3, o4, o5, o6, o7, o8, o9 = point_moments(z_out[u], xn[u], y_out, ref, w_out)
        j = u + offset
        columns[0, j] += m0 + o0
        columns[1, j] += m1 + o1
        columns[2, j] += m2 + o2
        columns[3, j] += m3 + o3
        columns[4, j] += m4 + o4
        columns[5, j] += m5 + o5
        columns[6, j] += m6 + o6
        columns[7, j] += m7 + o7
        columns[8, j] += m8 + o8
        columns[9, j] += m9 + o9


@numba.njit(**JIT)
def _load_window_sums(columns, half, u0, m, s):
    """Sums over the k columns around pixels u0 … u0 + m − 1 into ``s`` (lanes m … CHUNK − 1
    get empty windows). Windows of 3, 5 and 7 add their columns directly, vectorised; wider
    ones keep a running sum, whose cost does not grow with k."""
    for c in range(10):
        row = columns[c, u0:]  # a view indexed from 0: the compiler knows no index is negative
        out = s[c * CHUNK : (c + 1) * CHUNK]
        if half == 1:
            for i in range(m):
                out[i] = row[i] + row[i + 1] + row[i + 2]
        elif half == 2:
            for i in range(m):
                out[i] = row[i] + row[i + 1] + row[i + 2] + row[i + 3] + row[i + 4]
        elif half == 3:
            for i in range(m):
                out[i] = row[i] + row[i + 1] + row[i + 2] + row[i + 3] + row[i + 4] + row[i + 5] + row[i + 6]
        else:
            total = 0.0
            for j in range(2 * half + 1):
                total += row[j]
            for i in range(m):
                out[i] = total
                total += row[i + 2 * half + 1] - row[i]
        out[m:] = 0.0


@numba.njit(**JIT)
def window_band(depth, xn, yn, half, min_points, ref, v0, v1, points, normals, curvature, valid, cosine):
    """Window-mode geometry of rows [v0, v1): the column sums over the k rows around the
    current row change by one entering and one leaving row."""
    height, width = depth.shape
    k = 2 * half + 1
    columns = np.zeros((10, width + 2 * half))
    scratch = np.empty(SCRATCH_ROWS * CHUNK)
    scratch32 = np.empty(SCRATCH32_ROWS * CHUNK, dtype=np.float32)
    first = max(v0 - half, 0)
    for r in range(v0 - half, v1 + half):
        entering = r if 0 <= r < height else -1
        leaving = r - k if r - k >= first else -1
        _update_columns(depth, xn, yn, ref, entering, leaving, half, columns)
        v = r - half
        if v >= v0:
            store_points(depth, xn, yn, v, points)
            for u0 in range(0, width, CHUNK):
                m = min(CHUNK, width - u0)
                _load_window_sums(columns, half, u0, m, scratch)
                load_points(depth, xn, yn, v, u0, m, scratch)
                solve_chunk(scratch, scratch32, min_points)
                store_chunk(scratch, v, u0, m, normals, curvature, valid, cosine)


@numba.njit(**JIT, parallel=True)
def window_bands(depth, xn, yn, half, min_points, ref, bands, points, normals, curvature, valid, cosine):
    for b in numba.prange(bands.shape[0]):
        window_band(
            depth,
            xn,
            yn,
            half,
            min_points,
            ref,
            bands[b, 0],
            bands[b, 1],
            points,
            normals,
            curvature,
            valid,
            cosine,
        )
