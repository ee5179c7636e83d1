"""Radius-mode normals of a whole frame: the moments of the points within ρ of each point.

Each pixel visits a window provably large enough to hold every point within ρ and adds the
moments of those closer than ρ with a branch-free inner loop; a chunk of pixels at a time is
then solved by :func:`.pca.solve_chunk`.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from .pca import (
    CHUNK,
    INLINE,
    JIT,
    Q_N,
    Q_SX,
    Q_SXX,
    Q_SXY,
    Q_SXZ,
    Q_SY,
    Q_SYY,
    Q_SYZ,
    Q_SZ,
    Q_SZZ,
    SCRATCH32_ROWS,
    SCRATCH_ROWS,
    load_points,
    solve_chunk,
    store_chunk,
    store_points,
)

__all__ = ["radius_planes", "radius_band", "radius_bands"]

#: Coordinate given to pixels without depth in radius mode: no point is within ρ of it.
_FAR = 1e30


@numba.njit(**JIT)
def radius_planes(depth, xn, yn):
    """(3, H + 1, W) float64 x, y, z of every pixel's point; far away where there is no
    depth, and in the extra last row (padding)."""
    height, width = depth.shape
    planes = np.full((3, height + 1, width), _FAR)
    for r in range(height):
        ray_y = yn[r]
        for u in range(width):
            z = depth[r, u]
            if z > 0:
                planes[0, r, u] = xn[u] * z
                planes[1, r, u] = ray_y * z
                planes[2, r, u] = z
    return planes


#: Rows of candidates summed by one loop in radius mode: the vectorised loop over a row's
#: candidates is short, and folding its vector sums into scalars once per row cost as much
#: as the candidates themselves.
_ROWS_AT_ONCE = 4
#: The candidates of a row are visited in multiples of this many, so that the vectorised
#: loop over them needs no scalar remainder (the extra ones lie beyond the reach: outside ρ).
_SPAN_MULTIPLE = 4


@numba.njit(**INLINE)
def _masked_moments(x, y, z, px, py, pz, r2):
    """The ten moments of d = q − p if ‖d‖² ≤ r2, else zeros (no branch)."""
    dx, dy, dz = x - px, y - py, z - pz
    inside = dx * dx + dy * dy + dz * dz <= r2
    dx = dx if inside else 0.0
    dy = dy if inside else 0.0
    dz = dz if inside else 0.0
    return (1.0 if inside else 0.0), dx, dy, dz, dx * dx, dx * dy, dx * dz, dy * dy, dy * dz, dz * dz


#: The kernel settings of the candidate sums: "reassoc" lets the compiler vectorise the sums.
_SUMS: dict[str, Any] = dict(JIT, fastmath={"contract", "reassoc"})


@numba.njit(**_SUMS)
def _ball_moments(planes, rows, u_lo, span, px, py, pz, r2):
    """Moments about p of the candidates within √r2 among columns u_lo … u_lo + span − 1 of
    the _ROWS_AT_ONCE rows ``rows`` (the last row of ``planes`` is far away: padding)."""
    xs, ys, zs = planes[0], planes[1], planes[2]
    x0, y0, z0 = xs[rows[0], u_lo:], ys[rows[0], u_lo:], zs[rows[0], u_lo:]
    x1, y1, z1 = xs[rows[1], u_lo:], ys[rows[1], u_lo:], zs[rows[1], u_lo:]
    x2, y2, z2 = xs[rows[2], u_lo:], ys[rows[2], u_lo:], zs[rows[2], u_lo:]
    x3, y3, z3 = xs[rows[3], u_lo:], ys[rows[3], u_lo:], zs[rows[3], u_lo:]
    n = m1x = m1y = m1z = 0.0
    sxx = sxy = sxz = syy = syz = szz = 0.0
    for t in range(span):
        a = _masked_moments(x0[t], y0[t], z0[t], px, py, pz, r2)
        b = _masked_moments(x1[t], y1[t], z1[t], px, py, pz, r2)
        c = _masked_moments(x2[t], y2[t], z2[t], px, py, pz, r2)
        d = _masked_moments(x3[t], y3[t], z3[t], px, py, pz, r2)
        n += a[0] + b[0] + c[0] + d[0]
        m1x += a[1] + b[1] + c[1] + d[1]
        m1y += a[2] + b[2] + c[2] + d[2]
        m1z += a[3] + b[3] + c[3] + d[3]
        sxx += a[4] + b[4] + c[4] + d[4]
        sxy += a[5] + b[5] + c[5] + d[5]
        sxz += a[6] + b[6] + c[6] + d[6]
        syy += a[7] + b[7] + c[7] + d[7]
        syz += a[8] + b[8] + c[8] + d[8]
        szz += a[9] + b[9] + c[9] + d[9]
    return n, m1x, m1y, m1z, sxx, sxy, sxz, syy, syz, szz


@numba.njit(**JIT)
def _radius_sums(planes, radius, fx, fy, v, u0, m, s):
    """Moments about p of the points within ``radius`` of each point p of pixels
    u0 … u0 + m − 1 of row v, into the scratch ``s`` (empty lanes beyond m and without depth).

    A point q with ‖q − p‖ ≤ ρ projects at most f·ρ·‖p‖ / (p_z·(p_z − ρ)) pixels from p
    along an image axis of focal length f, so that half-width (capped at the image) holds
    every neighbour. The candidates of that window are summed, masked by ‖q − p‖ ≤ ρ,
    without branches (``planes`` puts pixels without depth far away), _ROWS_AT_ONCE rows
    per loop.
    """
    xs, zs = planes[0], planes[2]
    height, width = xs.shape[0] - 1, xs.shape[1]
    cap = max(height, width)
    r2 = radius * radius
    rows = np.empty(_ROWS_AT_ONCE, dtype=np.int64)
    for i in range(CHUNK):
        n = m1x = m1y = m1z = 0.0
        sxx = sxy = sxz = syy = syz = szz = 0.0
        u = u0 + i
        if i < m and zs[v, u] < _FAR:
            px, py, pz = xs[v, u], planes[1, v, u], zs[v, u]
            if pz > radius:
                spread = radius * math.sqrt(px * px + py * py + pz * pz) / (pz * (pz - radius))
                half_u = int(min(math.ceil(fx * spread), cap))
                half_v = int(min(math.ceil(fy * spread), cap))
            else:
                half_u = half_v = cap
            u_lo, u_hi = max(u - half_u, 0), min(u + half_u + 1, width)
            span = min(u_hi - u_lo + (u_lo - u_hi) % _SPAN_MULTIPLE, width)
            u_lo = min(u_lo, width - span)
            v_lo, v_hi = max(v - half_v, 0), min(v + half_v + 1, height)
            for first in range(v_lo, v_hi, _ROWS_AT_ONCE):
                for j in range(_ROWS_AT_ONCE):
                    rows[j] = first + j if first + j < v_hi else height  # the far padding row
                part = _ball_moments(planes, rows, u_lo, span, px, py, pz, r2)
                n += part[0]
                m1x += part[1]
                m1y += part[2]
                m1z += part[3]
                sxx += part[4]
                sxy += part[5]
                sxz += part[6]
                syy += part[7]
                syz += part[8]
                szz += part[9]
        s[Q_N * CHUNK + i], s[Q_SX * CHUNK + i], s[Q_SY * CHUNK + i], s[Q_SZ * CHUNK + i] = n, m1x, m1y, m1z
        s[Q_SXX * CHUNK + i], s[Q_SXY * CHUNK + i], s[Q_SXZ * CHUNK + i] = sxx, sxy, sxz
        s[Q_SYY * CHUNK + i], s[Q_SYZ * CHUNK + i], s[Q_SZZ * CHUNK + i] = syy, syz, szz


@numba.njit(**JIT)
def radius_band(
    planes, depth, xn, yn, radius, fx, fy, min_points, v0, v1, points, normals, curvature, valid, cosine
):
    """Radius-mode geometry of rows [v0, v1), a chunk of pixels at a time."""
    width = depth.shape[1]
    scratch = np.empty(SCRATCH_ROWS * CHUNK)
    scratch32 = np.empty(SCRATCH32_ROWS * CHUNK, dtype=np.float32)
    for v in range(v0, v1):
        store_points(depth, xn, yn, v, points)
        for u0 in range(0, width, CHUNK):
            m = min(CHUNK, width - u0)
            _radius_sums(planes, radius, fx, fy, v, u0, m, scratch)
            load_points(depth, xn, yn, v, u0, m, scratch)
            solve_chunk(scratch, scratch32, min_points)
            store_chunk(scratch, v, u0, m, normals, curvature, valid, cosine)


@numba.njit(**JIT, parallel=True)
def radius_bands(
    planes, depth, xn, yn, radius, fx, fy, min_points, bands, points, normals, curvature, valid, cosine
):
    for b in numba.prange(bands.shape[0]):
        radius_band(
            planes,
            depth,
            xn,
            yn,
            radius,
            fx,
            fy,
            min_points,
            bands[b, 0],
            bands[b, 1],
            points,
            normals,
            curvature,
            valid,
            cosine,
        )
