"""The PCA geometry of chosen pixels only (window mode): what a sampler that proposes a few
pixels needs, rather than a normal map of the whole image.

A pixel's neighbourhood moments are summed directly over its k×k window (in float64 about
the same reference point as :func:`~geosparse.geometry.estimate_normals`) and solved by the
same vectorised per-chunk solver, so a pixel gets the normal, curvature, validity and view
cosine of the whole-image estimate up to the rounding of a different order of additions
(far below float32 resolution on surface patches). It costs a k²-point sum per pixel instead
of the running sums of the whole image: cheaper as long as fewer than about a quarter of the
pixels are asked for.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..intrinsics import IntrinsicsLike
from ..validation import as_depth, check_intrinsics
from .normals import check_window_fits, float32_rays
from .pca import (
    CHUNK,
    JIT,
    Q_COS,
    Q_PX,
    Q_PY,
    Q_PZ,
    SCRATCH32_ROWS,
    SCRATCH_ROWS,
    point_moments,
    reference_point,
    solve_chunk,
    solve_moments,
)

__all__ = ["view_cosine_at", "window_geometry", "cosines_at", "cosine_of_pixel", "pixel_scratch"]


def window_geometry(depth: np.ndarray, intrinsics, window: int, min_points: int) -> tuple:
    """The frame arguments of :func:`cosines_at`, in order: depth (H, W) float32 metres,
    xn (W,) and yn (H,) float32 rays, half = window // 2, min_points, the (3,) float64
    reference point; for a validated ``depth`` (0 = missing) and checked intrinsics."""
    check_window_fits(window, depth.shape)
    xn, yn = float32_rays(depth.shape, intrinsics)
    return depth, xn, yn, window // 2, min_points, reference_point(depth, xn, yn)


@numba.njit(**JIT)
def _load_pixel(depth, xn, yn, half, ref, v, u, lane, s):
    """The window sums and the point of pixel (v, u) into lane ``lane`` of the scratch."""
    height, width = depth.shape
    t0 = t1 = t2 = t3 = t4 = t5 = t6 = t7 = t8 = t9 = 0.0
    for vv in range(max(0, v - half), min(height, v + half + 1)):
        ray_y = yn[vv]
        for uu in range(max(0, u - half), min(width, u + half + 1)):
            m0, m1, m2, m3, m4, m5, m6, m7, m8, m9 = point_moments(depth[vv, uu], xn[uu], ray_y, ref, 1.0)
            t0 += m0
            t1 += m1
            t2 += m2
            t3 += m3
            t4 += m4
            t5 += m5
            t6 += m6
            t7 += m7
            t8 += m8
            t9 += m9
    for c, total in enumerate((t0, t1, t2, t3, t4, t5, t6, t7, t8, t9)):
        s[c * CHUNK + lane] = total
    z = depth[v, u]
    s[Q_PX * CHUNK + lane] = xn[u] * z
    s[Q_PY * CHUNK + lane] = yn[v] * z
    s[Q_PZ * CHUNK + lane] = z


@numba.njit(cache=True)
def pixel_scratch():
    """The float64 working memory :func:`cosine_of_pixel` takes (one per caller, reused)."""
    return np.empty(SCRATCH_ROWS * CHUNK)


@numba.njit(**JIT)
def cosine_of_pixel(depth, xn, yn, half, min_points, ref, flat, s):
    """float32 view cosine of one flat pixel (0 where it gets no normal), for a caller that
    needs pixels one at a time: the per-lane steps of the chunk solver on lane 0 of the
    :func:`pixel_scratch` ``s``."""
    width = depth.shape[1]
    _load_pixel(depth, xn, yn, half, ref, flat // width, flat % width, 0, s)
    n, sx, sy, sz = s[0], s[CHUNK], s[2 * CHUNK], s[3 * CHUNK]
    sxx, sxy, sxz = s[4 * CHUNK], s[5 * CHUNK], s[6 * CHUNK]
    syy, syz, szz = s[7 * CHUNK], s[8 * CHUNK], s[9 * CHUNK]
    px, py, pz = s[Q_PX * CHUNK], s[Q_PY * CHUNK], s[Q_PZ * CHUNK]
    nx, ny, nz, kappa, cos, ok = solve_moments(
        n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz, px, py, pz, min_points
    )
    return np.float32(cos)


@numba.njit(**JIT)
def cosines_at(depth, xn, yn, half, min_points, ref, pixels, out):
    """``out[j]`` = float32 view cosine |nᵀp|/‖p‖ of flat pixel ``pixels[j]`` (0 where it gets
    no normal), for (M,) int64 ``pixels`` and (M,) float32 ``out``."""
    width = depth.shape[1]
    scratch = np.empty(SCRATCH_ROWS * CHUNK)
    scratch32 = np.empty(SCRATCH32_ROWS * CHUNK, dtype=np.float32)
    for start in range(0, pixels.size, CHUNK):
        m = min(CHUNK, pixels.size - start)
        for lane in range(m):
            flat = pixels[start + lane]
            _load_pixel(depth, xn, yn, half, ref, flat // width, flat % width, lane, scratch)
        for c in range(Q_PZ + 1):
            scratch[c * CHUNK + m : (c + 1) * CHUNK] = 0.0
        solve_chunk(scratch, scratch32, min_points)
        for lane in range(m):
            out[start + lane] = scratch[Q_COS * CHUNK + lane]


def view_cosine_at(
    depth: ArrayLike, intrinsics: IntrinsicsLike, pixels: ArrayLike, *, window: int = 5, min_points: int = 5
) -> np.ndarray:
    """(M,) float32 view cosine |nᵀp|/‖p‖ of the window-mode PCA normal at the flat pixel
    indices ``pixels`` of ``depth`` ((H, W) metres, 0/NaN/inf = missing); 0 where a pixel gets
    no normal. Equals ``estimate_normals(depth, intrinsics, window=window,
    min_points=min_points).view_cosine().ravel()[pixels]`` to rounding.

    Examples
    --------
    >>> import numpy as np
    >>> from geosparse import Intrinsics
    >>> depth = np.full((4, 5), 2.0, np.float32)  # a wall 2 m in front of the camera
    >>> intr = Intrinsics(fx=2.0, fy=2.0, cx=2.0, cy=1.5)
    >>> from geosparse.geometry import view_cosine_at
    >>> view_cosine_at(depth, intr, [0, 7]).round(4)  # the corner, and (row 1, column 2)
    array([0.6247, 0.9701], dtype=float32)
    """
    depth = as_depth(depth, allow_nonfinite=True)
    intr = check_intrinsics(intrinsics, depth)
    pixels = np.ascontiguousarray(pixels, dtype=np.int64).ravel()
    if pixels.size and not (0 <= pixels.min() and pixels.max() < depth.size):
        raise ConfigError(f"pixel indices must lie in [0, {depth.size}) for the {depth.shape} depth map")
    out = np.empty(pixels.size, dtype=np.float32)
    cosines_at(*window_geometry(depth, intr, window, min_points), pixels, out)
    return out
