"""The PCA kernels every normal estimate of the package is made of (docs/method.md, The sampler).

One layer, shared by the full-frame estimate (:mod:`.window`, :mod:`.radius`) and the
per-pixel one (:mod:`.normals_at`); the torch path (:mod:`geosparse.torch.normals`) writes the
same formulas with tensors and is tested against these kernels:

- the moments of a neighbourhood: count, Σp and Σppᵀ of its points in float64, about a
  reference point near the data (:func:`reference_point`, :func:`point_moments`);
- the 3×3 symmetric eigen-solver: the covariance divided by its trace
  (:func:`normalised_covariance`), λ1 by float32 Halley steps on the characteristic cubic and
  one float64 Newton step (:func:`halley_step`, :func:`newton_polish`), the trigonometric root
  where those have not converged (:func:`trigonometric_root`), the eigenvector as the largest
  cross product of the rows of C − λ1·I (:func:`oriented_normal`);
- the camera-facing sign (nᵀp < 0) and the view cosine |nᵀp|/‖p‖, in :func:`oriented_normal`;
- a chunk of :data:`CHUNK` pixels solved together in loops the compiler vectorises
  (:func:`solve_chunk`, its scratch layout ``Q_*``), or one pixel alone (:func:`solve_moments`).

These are numba kernels for the package's own normal estimators; the public estimates are
:func:`geosparse.geometry.estimate_normals` and :func:`geosparse.geometry.view_cosine_at`.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

__all__ = [
    "JIT",
    "INLINE",
    "DEGENERACY_RATIO",
    "ROOT_STEPS",
    "ROOT_TOLERANCE",
    "reference_point",
    "point_moments",
    "normalised_covariance",
    "halley_step",
    "newton_polish",
    "trigonometric_root",
    "smallest_root",
    "oriented_normal",
    "solve_moments",
    "solve_moments_array",
    "CHUNK",
    "SCRATCH_ROWS",
    "SCRATCH32_ROWS",
    "store_points",
    "load_points",
    "solve_chunk",
    "store_chunk",
]

#: A neighbourhood whose second eigenvalue is below this fraction of the largest one is
#: (numerically) a line or a single point: it defines no plane and gets no normal.
DEGENERACY_RATIO = 1e-9

# The per-pixel solve, written without early exits and inlined into the loops
# over a chunk of pixels, so that those loops vectorise.
# error_model="numpy": no zero-division checks, so loops vectorise; "contract": fused multiply-adds
JIT: dict[str, Any] = dict(cache=True, error_model="numpy", fastmath={"contract"})
INLINE: dict[str, Any] = dict(JIT, inline="always")


@numba.njit(**INLINE)
def normalised_covariance(n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz):
    """C/tr(C) from a neighbourhood's count, sums and sums of products, and its invariants.

    n²·C = n·Σppᵀ − Σp·Σpᵀ needs no division by n; dividing by its trace leaves the
    eigenvectors, makes the eigenvalues sum to 1 (so λ1 is the curvature) and keeps every
    later quantity near 1 in magnitude. Returns a00, a01, a02, a11, a12, a22, c2 (sum of the
    principal 2×2 minors), det and whether the trace was positive.
    """
    m00, m01, m02 = n * sxx - sx * sx, n * sxy - sx * sy, n * sxz - sx * sz
    m11, m12, m22 = n * syy - sy * sy, n * syz - sy * sz, n * szz - sz * sz
    trace = m00 + m11 + m22
    spread = trace > 0.0
    inv = 1.0 / trace if spread else 0.0
    a00, a01, a02, a11, a12, a22 = m00 * inv, m01 * inv, m02 * inv, m11 * inv, m12 * inv, m22 * inv
    c2 = a00 * a11 - a01 * a01 + a00 * a22 - a02 * a02 + a11 * a22 - a12 * a12
    det = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)
    return a00, a01, a02, a11, a12, a22, c2, det, spread


#: Halley steps toward λ1, and the size of a step (relative to the trace) below which the
#: root counts as converged (else the trigonometric formula is used): Halley converges
#: cubically, so the error left after such a step is far below float64 resolution.
ROOT_STEPS = 5
ROOT_TOLERANCE = 1e-6


# float32 constants, so that the Halley steps stay in float32 arithmetic
_ZERO, _ONE, _TWO, _THREE, _SIX, _TINY = (np.float32(c) for c in (0.0, 1.0, 2.0, 3.0, 6.0, 1e-30))


@numba.njit(**INLINE)
def halley_step(lam, c2, det):
    """One float32 Halley step toward the smallest root of f(λ) = λ³ − λ² + c2·λ − det (the
    characteristic polynomial of a trace-1 covariance); 0 where it cannot be taken.

    All roots of f are real and ≥ 0, so the iteration started at 0 climbs to λ1 from
    below, in 3–5 steps on surface patches: much cheaper than acos and cos.
    """
    f = ((lam - _ONE) * lam + c2) * lam - det
    df = (_THREE * lam - _TWO) * lam + c2
    denominator = _TWO * df * df - f * (_SIX * lam - _TWO)
    usable = denominator > _TINY
    return _TWO * f * df / (denominator if usable else _ONE) if usable else _ZERO


@numba.njit(**INLINE)
def newton_polish(lam, c2, det):
    """λ after one Newton step on f: a float32-accurate root becomes float64-accurate."""
    f = ((lam - 1.0) * lam + c2) * lam - det
    df = (3.0 * lam - 2.0) * lam + c2
    return lam - f / df if df > 1e-30 else lam


@numba.njit(**JIT)
def trigonometric_root(c2, det):
    """λ1 of a trace-1 covariance by the trigonometric solution of the cubic (any eigengap)."""
    if not (det > 0.0):
        return 0.0
    q = 1.0 / 3.0
    p = math.sqrt(max(q * q - c2 / 3.0, 0.0))
    if p <= 0.0:
        return q
    r = (q * q * q - 0.5 * q * c2 + 0.5 * det) / (p * p * p)
    r = min(1.0, max(-1.0, r))
    return max(q + 2.0 * p * math.cos(math.acos(r) / 3.0 + 2.0 * math.pi / 3.0), 0.0)


@numba.njit(**INLINE)
def oriented_normal(a00, a01, a02, a11, a12, a22, c2, lam1, usable, px, py, pz):
    """Unit eigenvector of λ1 facing the camera, curvature and view cosine of point p.

    The rows of C − λ1·I span the plane orthogonal to v1, so the largest of their cross
    products (the columns of its adjugate) is v1. λ2 and λ3 are the roots of
    x² − rest·x + prod (rest = 1 − λ1, prod = c2 − λ1·rest); the neighbourhood spans a plane
    unless λ2 ≤ DEGENERACY_RATIO·λ3, i.e. prod·(1 + r)² ≤ r·rest², since prod/rest² =
    t/(1 + t)² grows with t = λ2/λ3. Returns nx, ny, nz, κ, cos θ, ok (zeros unless ok).
    """
    rest = 1.0 - lam1
    prod = c2 - lam1 * rest
    ratio = DEGENERACY_RATIO
    planar = prod * ((1.0 + ratio) * (1.0 + ratio)) > ratio * rest * rest
    r0x, r0y, r0z = a00 - lam1, a01, a02
    r1x, r1y, r1z = a01, a11 - lam1, a12
    r2x, r2y, r2z = a02, a12, a22 - lam1
    c0x, c0y, c0z = r0y * r1z - r0z * r1y, r0z * r1x - r0x * r1z, r0x * r1y - r0y * r1x
    c1x, c1y, c1z = r0y * r2z - r0z * r2y, r0z * r2x - r0x * r2z, r0x * r2y - r0y * r2x
    c2x, c2y, c2z = r1y * r2z - r1z * r2y, r1z * r2x - r1x * r2z, r1x * r2y - r1y * r2x
    d0 = c0x * c0x + c0y * c0y + c0z * c0z
    d1 = c1x * c1x + c1y * c1y + c1z * c1z
    d2 = c2x * c2x + c2y * c2y + c2z * c2z
    first = (d0 >= d1) & (d0 >= d2)
    second = (not first) & (d1 >= d2)
    vx = c0x if first else (c1x if second else c2x)
    vy = c0y if first else (c1y if second else c2y)
    vz = c0z if first else (c1z if second else c2z)
    d = d0 if first else (d1 if second else d2)
    ok = usable & planar & (d > 0.0)
    scale = 1.0 / math.sqrt(d if ok else 1.0)
    dot = (vx * px + vy * py + vz * pz) * scale
    flip = (-scale if dot > 0.0 else scale) if ok else 0.0
    norm = math.sqrt(np.float32(px * px + py * py + pz * pz))
    cos = min(np.float32(abs(dot)) / (norm if ok else np.float32(1.0)), np.float32(1.0))
    return vx * flip, vy * flip, vz * flip, (lam1 if ok else 0.0), (cos if ok else np.float32(0.0)), ok


# ----------------------------------------------------------------------------- moments
@numba.njit(**JIT)
def reference_point(depth, xn, yn):
    """float64 (3,) mean of the valid points of every 4th row and column (their overall
    mean if none): the moments are taken about it, so that they cancel little."""
    height, width = depth.shape
    for stride in (4, 1):
        n = 0
        sx = sy = sz = 0.0
        for v in range(0, height, stride):
            for u in range(0, width, stride):
                z = depth[v, u]
                if z > 0:
                    sx += xn[u] * z
                    sy += yn[v] * z
                    sz += z
                    n += 1
        if n > 0:
            return np.array([sx / n, sy / n, sz / n])
    return np.zeros(3)


@numba.njit(**INLINE)
def point_moments(z, ray_x, ray_y, ref, weight):
    """The ten moments (count, x, y, z, xx, xy, xz, yy, yz, zz) about ``ref`` of the float32
    point of depth z on the ray (ray_x, ray_y, 1), in float64, times ``weight`` (0 without
    depth)."""
    w = weight if z > 0 else 0.0
    x = np.float64(ray_x * z) - ref[0]
    y = np.float64(ray_y * z) - ref[1]
    c = np.float64(z) - ref[2]
    wx, wy, wc = w * x, w * y, w * c
    return w, wx, wy, wc, wx * x, wx * y, wx * c, wy * y, wy * c, wc * c


@numba.njit(**INLINE)
def smallest_root(c2, det):
    """λ1 of a trace-1 covariance from its invariants, for one pixel: the float32 Halley steps,
    the float64 Newton polish, and the trigonometric root where the steps have not converged
    (the per-lane stages of :func:`solve_chunk`, in the same order); 0 where det ≤ 0."""
    c2_32, det_32 = np.float32(c2), np.float32(det)
    lam32, step = np.float32(0.0), np.float32(0.0)
    for _ in range(ROOT_STEPS):
        step = halley_step(lam32, c2_32, det_32)
        lam32 -= step
    if not (det > 0.0):
        return 0.0
    if -step > ROOT_TOLERANCE:
        return trigonometric_root(c2, det)
    return newton_polish(np.float64(lam32), c2, det)


@numba.njit(**INLINE)
def solve_moments(n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz, px, py, pz, min_points):
    """Normal, curvature and view cosine of one pixel from its neighbourhood's ten moments and
    its point p (pz > 0: it has depth): nx, ny, nz (unit, facing the camera), κ, cos θ, ok
    (zeros unless ok); equal to :func:`solve_chunk` on the same lane."""
    a00, a01, a02, a11, a12, a22, c2, det, spread = normalised_covariance(
        n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz
    )
    usable = spread & (n >= min_points) & (pz > 0.0)
    lam = smallest_root(c2, det)
    return oriented_normal(a00, a01, a02, a11, a12, a22, c2, lam, usable, px, py, pz)


# ----------------------------------------------------------------------------- chunks
@numba.njit(**JIT)
def store_points(depth, xn, yn, r, points):
    ray_y = yn[r]
    z_row, block = depth[r], points[r]
    for u in range(depth.shape[1]):
        z = z_row[u]
        block[u, 0] = xn[u] * z
        block[u, 1] = ray_y * z
        block[u, 2] = z


#: Pixels solved together. Their working values lie in one flat scratch array, quantity q
#: of lane i at ``q * CHUNK + i``: constant offsets, so that the compiler sees that the
#: quantities do not overlap and vectorises the loops over a chunk.
CHUNK = 128
(
    Q_N,
    Q_SX,
    Q_SY,
    Q_SZ,
    Q_SXX,
    Q_SXY,
    Q_SXZ,
    Q_SYY,
    Q_SYZ,
    Q_SZZ,
    Q_PX,
    Q_PY,
    Q_PZ,
    Q_A00,
    Q_A01,
    Q_A02,
    Q_A11,
    Q_A12,
    Q_A22,
    Q_C2,
    Q_DET,
    Q_USABLE,
    Q_LAMBDA,
    Q_LATE,
    Q_NX,
    Q_NY,
    Q_NZ,
    Q_KAPPA,
    Q_COS,
    Q_OK,
) = range(30)
SCRATCH_ROWS = 30
_C2_32, _DET_32, _LAMBDA_32, _STEP_32 = range(4)  # the float32 scratch of the Halley steps
SCRATCH32_ROWS = 4


@numba.njit(**JIT)
def load_points(depth, xn, yn, v, u0, m, s):
    ray_y = yn[v]
    z_row, x_rays = depth[v, u0 : u0 + m], xn[u0 : u0 + m]
    px, py, pz = (
        s[Q_PX * CHUNK : (Q_PX + 1) * CHUNK],
        s[Q_PY * CHUNK : (Q_PY + 1) * CHUNK],
        s[Q_PZ * CHUNK : (Q_PZ + 1) * CHUNK],
    )
    for i in range(m):
        z = z_row[i]
        px[i] = x_rays[i] * z
        py[i] = ray_y * z
        pz[i] = z
    px[m:] = 0.0
    py[m:] = 0.0
    pz[m:] = 0.0


@numba.njit(**JIT)
def solve_chunk(s, s32, min_points):
    """Normal, curvature, view cosine and validity of every lane of a loaded chunk.

    Each stage is a loop over all lanes, whose vectorised iterations are independent and
    overlap (a per-lane loop of Halley steps would chain their latencies). The Halley
    steps run in float32, eight lanes a vector and with cheap divisions (``s32`` holds
    their operands), and one float64 Newton step restores full precision; the few lanes
    whose iteration has not converged get the trigonometric root.
    """
    for i in range(CHUNK):
        n = s[Q_N * CHUNK + i]
        a00, a01, a02, a11, a12, a22, c2, det, spread = normalised_covariance(
            n,
            s[Q_SX * CHUNK + i],
            s[Q_SY * CHUNK + i],
            s[Q_SZ * CHUNK + i],
            s[Q_SXX * CHUNK + i],
            s[Q_SXY * CHUNK + i],
            s[Q_SXZ * CHUNK + i],
            s[Q_SYY * CHUNK + i],
            s[Q_SYZ * CHUNK + i],
            s[Q_SZZ * CHUNK + i],
        )
        s[Q_A00 * CHUNK + i], s[Q_A01 * CHUNK + i], s[Q_A02 * CHUNK + i] = a00, a01, a02
        s[Q_A11 * CHUNK + i], s[Q_A12 * CHUNK + i], s[Q_A22 * CHUNK + i] = a11, a12, a22
        s[Q_C2 * CHUNK + i], s[Q_DET * CHUNK + i] = c2, det
        s32[_C2_32 * CHUNK + i], s32[_DET_32 * CHUNK + i] = np.float32(c2), np.float32(det)
        s32[_LAMBDA_32 * CHUNK + i] = 0.0
        usable = spread & (n >= min_points) & (s[Q_PZ * CHUNK + i] > 0.0)
        s[Q_USABLE * CHUNK + i] = 1.0 if usable else 0.0
    for _ in range(ROOT_STEPS):
        for i in range(CHUNK):
            step = halley_step(s32[_LAMBDA_32 * CHUNK + i], s32[_C2_32 * CHUNK + i], s32[_DET_32 * CHUNK + i])
            s32[_LAMBDA_32 * CHUNK + i] -= step
            s32[_STEP_32 * CHUNK + i] = step
    pending = 0
    for i in range(CHUNK):
        c2, det = s[Q_C2 * CHUNK + i], s[Q_DET * CHUNK + i]
        positive = det > 0.0
        lam = newton_polish(np.float64(s32[_LAMBDA_32 * CHUNK + i]), c2, det)
        s[Q_LAMBDA * CHUNK + i] = lam if positive else 0.0
        late = positive & (-s32[_STEP_32 * CHUNK + i] > ROOT_TOLERANCE) & (s[Q_USABLE * CHUNK + i] > 0.0)
        s[Q_LATE * CHUNK + i] = 1.0 if late else 0.0
        pending += late
    for i in range(CHUNK if pending else 0):
        if s[Q_LATE * CHUNK + i] > 0.0:
            s[Q_LAMBDA * CHUNK + i] = trigonometric_root(s[Q_C2 * CHUNK + i], s[Q_DET * CHUNK + i])
    for i in range(CHUNK):
        nx, ny, nz, kappa, cos, ok = oriented_normal(
            s[Q_A00 * CHUNK + i],
            s[Q_A01 * CHUNK + i],
            s[Q_A02 * CHUNK + i],
            s[Q_A11 * CHUNK + i],
            s[Q_A12 * CHUNK + i],
            s[Q_A22 * CHUNK + i],
            s[Q_C2 * CHUNK + i],
            s[Q_LAMBDA * CHUNK + i],
            s[Q_USABLE * CHUNK + i] > 0.0,
            s[Q_PX * CHUNK + i],
            s[Q_PY * CHUNK + i],
            s[Q_PZ * CHUNK + i],
        )
        s[Q_NX * CHUNK + i], s[Q_NY * CHUNK + i], s[Q_NZ * CHUNK + i] = nx, ny, nz
        s[Q_KAPPA * CHUNK + i], s[Q_COS * CHUNK + i] = kappa, cos
        s[Q_OK * CHUNK + i] = 1.0 if ok else 0.0


@numba.njit(**JIT)
def store_chunk(s, v, u0, m, normals, curvature, valid, cosine):
    block = normals[v, u0 : u0 + m]
    for i in range(m):
        block[i, 0] = s[Q_NX * CHUNK + i]
        block[i, 1] = s[Q_NY * CHUNK + i]
        block[i, 2] = s[Q_NZ * CHUNK + i]
    row = curvature[v, u0 : u0 + m]
    for i in range(m):
        row[i] = s[Q_KAPPA * CHUNK + i]
    row = cosine[v, u0 : u0 + m]
    for i in range(m):
        row[i] = s[Q_COS * CHUNK + i]
    flags = valid[v, u0 : u0 + m]
    for i in range(m):
        flags[i] = s[Q_OK * CHUNK + i] > 0.0


@numba.njit(**JIT)
def _solve_all(moments, points, min_points, normals, curvature, cosine, ok):
    scratch = np.empty(SCRATCH_ROWS * CHUNK)
    scratch32 = np.empty(SCRATCH32_ROWS * CHUNK, dtype=np.float32)
    count = moments.shape[1]
    for start in range(0, count, CHUNK):
        m = min(CHUNK, count - start)
        for c in range(10):
            scratch[c * CHUNK : c * CHUNK + m] = moments[c, start : start + m]
            scratch[c * CHUNK + m : (c + 1) * CHUNK] = 0.0
        for c in range(3):
            scratch[(Q_PX + c) * CHUNK : (Q_PX + c) * CHUNK + m] = points[c, start : start + m]
            scratch[(Q_PX + c) * CHUNK + m : (Q_PX + c + 1) * CHUNK] = 0.0
        solve_chunk(scratch, scratch32, min_points)
        for i in range(m):
            normals[start + i, 0] = scratch[Q_NX * CHUNK + i]
            normals[start + i, 1] = scratch[Q_NY * CHUNK + i]
            normals[start + i, 2] = scratch[Q_NZ * CHUNK + i]
            curvature[start + i] = scratch[Q_KAPPA * CHUNK + i]
            cosine[start + i] = scratch[Q_COS * CHUNK + i]
            ok[start + i] = scratch[Q_OK * CHUNK + i] > 0.0


def solve_moments_array(
    moments: np.ndarray, points: np.ndarray, min_points: int = 3
) -> tuple[np.ndarray, ...]:
    """The chunk solver on given moments: what :func:`solve_chunk` makes of them, for checking
    the kernels against other implementations of the same formulas.

    Parameters
    ----------
    moments : (10, M) float64 count, Σx, Σy, Σz, Σxx, Σxy, Σxz, Σyy, Σyz, Σzz of M
        neighbourhoods (about any reference point).
    points : (3, M) float64 the point p of each pixel (metres, p_z > 0 for a pixel with depth),
        relative to the camera: it orients the normal and gives the view cosine.
    min_points : fewest neighbours of a pixel that gets a normal.

    Returns
    -------
    normals (M, 3) float64 (unit, nᵀp < 0), curvature (M,) float64, cosine (M,) float64,
    ok (M,) bool; zeros where not ok.

    Examples
    --------
    >>> import numpy as np
    >>> xy = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [0.5, 0.5]]) * 0.01
    >>> pts = np.column_stack([xy, np.full(5, 2.0)])  # a patch of the plane z = 2 m
    >>> moments = np.array([[5.0], *pts.sum(0)[:, None], *[[(pts[:, i] * pts[:, j]).sum()]
    ...     for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))]])
    >>> normals, curvature, cosine, ok = solve_moments_array(moments, np.array([[0.0], [0.0], [2.0]]))
    >>> normals.round(6).tolist(), bool(ok[0]), round(float(cosine[0]), 6)
    ([[0.0, 0.0, -1.0]], True, 1.0)
    """
    moments = np.ascontiguousarray(moments, dtype=np.float64)
    points = np.ascontiguousarray(points, dtype=np.float64)
    count = moments.shape[1]
    normals = np.zeros((count, 3))
    curvature, cosine = np.zeros(count), np.zeros(count)
    ok = np.zeros(count, dtype=np.bool_)
    _solve_all(moments, points, int(min_points), normals, curvature, cosine, ok)
    return normals, curvature, cosine, ok
