"""PCA surface normals and curvature of a depth map (docs/method.md, The sampler).

For every pixel i with depth, the neighbours N(i) are the valid pixels of a k×k window
centred on i (window mode) or the valid pixels whose points lie within a metric radius ρ of
p_i (radius mode). With μ the neighbours' mean and C = (1/|N|) Σ (p_j − μ)(p_j − μ)ᵀ, the
eigenvalues λ1 ≤ λ2 ≤ λ3 give the normal n = v1 and the curvature κ = λ1 / (λ1 + λ2 + λ3);
n is flipped so that nᵀp < 0 (it faces the camera).

Both modes run as one fused numba pass from the depth map: back-projection, neighbourhood
moments (count, Σp, Σppᵀ), the 3×3 eigenproblem and the view cosine |nᵀp|/‖p‖ of the
reliability score (kept with the normals, so that the score costs a copy), with no
(H, W, 3) float64 intermediate.

- Window mode keeps the ten moments of each column's k rows as running sums (a row enters,
  the row k above leaves), in float64 about a reference point near the data; the k×k sums
  of a row add k of those columns. The covariance, divided by its trace, is solved for a
  chunk of pixels at a time in loops the compiler vectorises: λ1 by Halley steps on the
  characteristic cubic in float32 and one float64 Newton step (the trigonometric solution
  for the few that have not converged), the eigenvector as the largest cross product of
  the rows of C − λ1·I, in float64.
- Radius mode visits, for each pixel, a window provably large enough to hold every point
  within ρ and adds the moments of those closer than ρ with a branch-free inner loop.

The image is cut into horizontal bands, one per numba thread; one thread runs serially.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated

import numba
import numpy as np

from .backprojection import pixel_rays
from .errors import ConfigError
from .options import ODD, POSITIVE, Range, check_fields
from .validation import as_depth, check_intrinsics

__all__ = [
    "SurfaceNormals",
    "estimate_normals",
    "NormalOptions",
    "DEFAULT_NORMALS",
    "DEGENERACY_RATIO",
    "MAX_RADIUS_M",
    "check_window_fits",
    "float32_rays",
]

#: Largest radius (metres) of radius mode: a neighbourhood a metre across is no longer a patch
#: of one surface in an RGB-D frame, and the candidates it spans grow with the radius squared.
MAX_RADIUS_M = 1.0

#: A neighbourhood whose second eigenvalue is below this fraction of the largest one is
#: (numerically) a line or a single point: it defines no plane and gets no normal.
DEGENERACY_RATIO = 1e-9


@dataclass(frozen=True)
class NormalOptions:
    """How the neighbourhood N(i) of a pixel is chosen (docs/method.md, The sampler).

    window : odd k ≥ 3, the k×k pixel window of window mode (ignored when ``radius`` is set).
    radius : metric radius ρ in metres, at most :data:`MAX_RADIUS_M`; switches to radius mode.
        None = window mode.
    min_points : a pixel with fewer valid neighbours (itself included) gets no normal (≥ 3:
        a plane needs 3 points; 5 is the paper's value).
    """

    window: Annotated[int, Range(3), ODD] = 5
    radius: Annotated[float, POSITIVE] | None = None
    min_points: Annotated[int, Range(3)] = 5

    def __post_init__(self):
        check_fields(self)
        if self.radius is not None and self.radius > MAX_RADIUS_M:
            raise ConfigError(
                f"radius {self.radius:g} m is larger than {MAX_RADIUS_M:g} m, more than one surface patch "
                "(and slow: the cost grows with the radius squared); use a few centimetres, e.g. 0.05"
            )


#: The neighbourhood used unless told otherwise: a 5×5 window, at least 5 points.
DEFAULT_NORMALS = NormalOptions()


@dataclass(frozen=True)
class SurfaceNormals:
    """Per-pixel PCA geometry of a depth map.

    Attributes
    ----------
    normals : (H, W, 3) float32, unit length, camera frame, facing the camera (nᵀp < 0);
        (0, 0, 0) where ``valid`` is False.
    curvature : (H, W) float32, λ1 / (λ1 + λ2 + λ3) in [0, 1/3]; 0 where not valid.
    valid : (H, W) bool, True where a normal could be estimated.
    points : (H, W, 3) float32 back-projected points in metres (0 where no depth).
    options : the neighbourhood they were estimated with.
    """

    normals: np.ndarray
    curvature: np.ndarray
    valid: np.ndarray
    points: np.ndarray
    options: NormalOptions
    #: (H, W) float32 |nᵀv| as computed with the normals (None: computed when asked for).
    _cosine: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape

    def view_cosine(self, power: float = 1.0) -> np.ndarray:
        """(H, W) float32 ``|nᵀv|^power`` with v = p/‖p‖ the unit viewing ray; 0 where not valid.

        Returns a new array on every call.
        """
        power = float(power)
        if self._cosine is None:
            return _view_cosine_power(self.normals, self.points, self.valid, power)
        return self._cosine**power  # ndarray's fast paths for 1 (a copy) and 2 (a square)


def estimate_normals(
    depth,
    intrinsics,
    *,
    window: int = DEFAULT_NORMALS.window,
    radius: float | None = DEFAULT_NORMALS.radius,
    min_points: int = DEFAULT_NORMALS.min_points,
) -> SurfaceNormals:
    """Estimate PCA normals and curvature for every pixel with depth.

    Parameters
    ----------
    depth : (H, W) float array, metres; 0, NaN and inf are "no measurement" and never enter
        a neighbourhood. Negative values raise :class:`~geosparse.errors.InvalidDepthError`.
    intrinsics : :class:`~geosparse.Intrinsics` or a spec for :meth:`Intrinsics.parse`.
    window, radius, min_points : the neighbourhood, see :class:`NormalOptions`. The window is
        at most 2·max(H, W) − 1, a window that already holds the whole image from every pixel.
        In radius mode candidates are taken from a per-pixel window provably large enough to
        hold every point within ρ.

    Returns
    -------
    :class:`SurfaceNormals`.
    """
    depth = as_depth(depth, allow_nonfinite=True)
    intr = check_intrinsics(intrinsics, depth)
    options = NormalOptions(window, radius, min_points)
    height, width = depth.shape
    xn, yn = float32_rays(depth.shape, intr)
    if options.radius is None:
        check_window_fits(options.window, depth.shape)
        ref = _reference_point(depth, xn, yn)
        args = (depth, xn, yn, options.window // 2, options.min_points, ref)
        kernels = (_window_band, _window_bands)
    else:
        planes = _radius_planes(depth, xn, yn)
        args = (planes, depth, xn, yn, options.radius, intr.fx, intr.fy, options.min_points)
        kernels = (_radius_band, _radius_bands)
    out = _allocate(height, width)
    bands = _row_bands(height)
    if bands.shape[0] == 1:
        kernels[0](*args, 0, height, *out)
    else:
        kernels[1](*args, bands, *out)
    points, normals, curvature, valid, cosine = out
    return SurfaceNormals(normals, curvature, valid, points, options, cosine)


def float32_rays(shape: tuple[int, int], intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(W,) and (H,) float32 normalised image coordinates (u − cx)/fx and (v − cy)/fy of
    :func:`~geosparse.backprojection.pixel_rays`: in float32, as backproject() multiplies
    them, so that the kernels' points agree with it bit for bit."""
    xn, yn = pixel_rays(*shape, intrinsics)
    return (
        np.ascontiguousarray(xn.ravel(), dtype=np.float32),
        np.ascontiguousarray(yn.ravel(), dtype=np.float32),
    )


def check_window_fits(window: int, shape: tuple[int, ...]) -> None:
    """:class:`ConfigError` for a window beyond 2·max(H, W) − 1 pixels, from where on every
    window holds the whole image: it would only cost memory (window rows of running sums)."""
    height, width = shape[-2:]
    largest = 2 * max(height, width) - 1
    if window > largest and largest < 3:
        raise ConfigError(
            f"the {width}x{height} image is too small for surface normals: the smallest window (3) "
            "already holds it whole; use a sampler without geometry (uniform) or a larger frame"
        )
    if window > largest:
        raise ConfigError(
            f"window {window} is too large for the {width}x{height} image: a window of {largest} "
            f"already holds the whole image from every pixel; use an odd window of at most {largest}"
        )


def _allocate(height: int, width: int) -> tuple[np.ndarray, ...]:
    """points, normals, curvature, valid, cosine (C-contiguous, written by the kernels).

    They are carved out of one block: large enough for the allocator to hand out huge
    pages, so that first touching the fresh memory costs a few page faults, not thousands
    (about as long as the normals themselves took otherwise).
    """
    layout = (  # float32 ones first, so that every array is aligned
        ((height, width, 3), np.float32),
        ((height, width, 3), np.float32),
        ((height, width), np.float32),
        ((height, width), np.float32),
        ((height, width), np.bool_),
    )
    sizes = [math.prod(shape) * np.dtype(dtype).itemsize for shape, dtype in layout]
    block = np.empty(sum(sizes), dtype=np.uint8)
    arrays, start = [], 0
    for (shape, dtype), size in zip(layout, sizes):
        arrays.append(block[start : start + size].view(dtype).reshape(shape))
        start += size
    points, normals, curvature, cosine, valid = arrays
    return points, normals, curvature, valid, cosine


#: Rows a band should have at least, so that its halo of k − 1 rows stays a small overhead.
_MIN_BAND_ROWS = 32


def _row_bands(height: int) -> np.ndarray:
    """(B, 2) int64 row ranges [start, stop), one per numba thread (fewer for small images)."""
    count = max(1, min(numba.get_num_threads(), height // _MIN_BAND_ROWS))
    edges = np.linspace(0, height, count + 1).round().astype(np.int64)
    return np.stack([edges[:-1], edges[1:]], axis=1)


# ----------------------------------------------------------------------------- eigen-solve
# Helpers of the per-pixel solve, written without early exits and inlined into the loops
# over a chunk of pixels, so that those loops vectorise.
# error_model="numpy": no zero-division checks, so loops vectorise; "contract": fused multiply-adds
_JIT = dict(cache=True, error_model="numpy", fastmath={"contract"})
_INLINE = dict(_JIT, inline="always")


@numba.njit(**_INLINE)
def _normalised_covariance(n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz):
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
_ROOT_STEPS = 5
_ROOT_TOLERANCE = 1e-6


# float32 constants, so that the Halley steps stay in float32 arithmetic
_ZERO, _ONE, _TWO, _THREE, _SIX, _TINY = (np.float32(c) for c in (0.0, 1.0, 2.0, 3.0, 6.0, 1e-30))


@numba.njit(**_INLINE)
def _halley_step(lam, c2, det):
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


@numba.njit(**_INLINE)
def _newton_polish(lam, c2, det):
    """λ after one Newton step on f: a float32-accurate root becomes float64-accurate."""
    f = ((lam - 1.0) * lam + c2) * lam - det
    df = (3.0 * lam - 2.0) * lam + c2
    return lam - f / df if df > 1e-30 else lam


@numba.njit(**_JIT)
def _trigonometric_root(c2, det):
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


@numba.njit(**_INLINE)
def _oriented_normal(a00, a01, a02, a11, a12, a22, c2, lam1, usable, px, py, pz):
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


# ----------------------------------------------------------------------------- window mode
@numba.njit(**_JIT)
def _reference_point(depth, xn, yn):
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


@numba.njit(**_INLINE)
def _moments(z, ray_x, ray_y, ref, weight):
    """The ten moments (count, x, y, z, xx, xy, xz, yy, yz, zz) about ``ref`` of the float32
    point of depth z on the ray (ray_x, ray_y, 1), in float64, times ``weight`` (0 without
    depth)."""
    w = weight if z > 0 else 0.0
    x = np.float64(ray_x * z) - ref[0]
    y = np.float64(ray_y * z) - ref[1]
    c = np.float64(z) - ref[2]
    wx, wy, wc = w * x, w * y, w * c
    return w, wx, wy, wc, wx * x, wx * y, wx * c, wy * y, wy * c, wc * c


@numba.njit(**_JIT)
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
        m0, m1, m2, m3, m4, m5, m6, m7, m8, m9 = _moments(z_in[u], xn[u], y_in, ref, w_in)
        o0, o1, o2, o3, o4, o5, o6, o7, o8, o9 = _moments(z_out[u], xn[u], y_out, ref, w_out)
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


@numba.njit(**_JIT)
def _store_points(depth, xn, yn, r, points):
    ray_y = yn[r]
    z_row, block = depth[r], points[r]
    for u in range(depth.shape[1]):
        z = z_row[u]
        block[u, 0] = xn[u] * z
        block[u, 1] = ray_y * z
        block[u, 2] = z


#: Pixels solved together. Their working values lie in one flat scratch array, quantity q
#: of lane i at ``q * _CHUNK + i``: constant offsets, so that the compiler sees that the
#: quantities do not overlap and vectorises the loops over a chunk.
_CHUNK = 128
(
    _N,
    _SX,
    _SY,
    _SZ,
    _SXX,
    _SXY,
    _SXZ,
    _SYY,
    _SYZ,
    _SZZ,
    _PX,
    _PY,
    _PZ,
    _A00,
    _A01,
    _A02,
    _A11,
    _A12,
    _A22,
    _C2,
    _DET,
    _USABLE,
    _LAMBDA,
    _LATE,
    _NX,
    _NY,
    _NZ,
    _KAPPA,
    _COS,
    _OK,
) = range(30)
_SCRATCH_ROWS = 30
_C2_32, _DET_32, _LAMBDA_32, _STEP_32 = range(4)  # the float32 scratch of the Halley steps
_SCRATCH32_ROWS = 4


@numba.njit(**_JIT)
def _load_window_sums(columns, half, u0, m, s):
    """Sums over the k columns around pixels u0 … u0 + m − 1 into ``s`` (lanes m … _CHUNK − 1
    get empty windows). Windows of 3, 5 and 7 add their columns directly, vectorised; wider
    ones keep a running sum, whose cost does not grow with k."""
    for c in range(10):
        row = columns[c, u0:]  # a view indexed from 0: the compiler knows no index is negative
        out = s[c * _CHUNK : (c + 1) * _CHUNK]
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


@numba.njit(**_JIT)
def _load_points(depth, xn, yn, v, u0, m, s):
    ray_y = yn[v]
    z_row, x_rays = depth[v, u0 : u0 + m], xn[u0 : u0 + m]
    px, py, pz = (
        s[_PX * _CHUNK : (_PX + 1) * _CHUNK],
        s[_PY * _CHUNK : (_PY + 1) * _CHUNK],
        s[_PZ * _CHUNK : (_PZ + 1) * _CHUNK],
    )
    for i in range(m):
        z = z_row[i]
        px[i] = x_rays[i] * z
        py[i] = ray_y * z
        pz[i] = z
    px[m:] = 0.0
    py[m:] = 0.0
    pz[m:] = 0.0


@numba.njit(**_JIT)
def _solve_chunk(s, s32, min_points):
    """Normal, curvature, view cosine and validity of every lane of a loaded chunk.

    Each stage is a loop over all lanes, whose vectorised iterations are independent and
    overlap (a per-lane loop of Halley steps would chain their latencies). The Halley
    steps run in float32, eight lanes a vector and with cheap divisions (``s32`` holds
    their operands), and one float64 Newton step restores full precision; the few lanes
    whose iteration has not converged get the trigonometric root.
    """
    for i in range(_CHUNK):
        n = s[_N * _CHUNK + i]
        a00, a01, a02, a11, a12, a22, c2, det, spread = _normalised_covariance(
            n,
            s[_SX * _CHUNK + i],
            s[_SY * _CHUNK + i],
            s[_SZ * _CHUNK + i],
            s[_SXX * _CHUNK + i],
            s[_SXY * _CHUNK + i],
            s[_SXZ * _CHUNK + i],
            s[_SYY * _CHUNK + i],
            s[_SYZ * _CHUNK + i],
            s[_SZZ * _CHUNK + i],
        )
        s[_A00 * _CHUNK + i], s[_A01 * _CHUNK + i], s[_A02 * _CHUNK + i] = a00, a01, a02
        s[_A11 * _CHUNK + i], s[_A12 * _CHUNK + i], s[_A22 * _CHUNK + i] = a11, a12, a22
        s[_C2 * _CHUNK + i], s[_DET * _CHUNK + i] = c2, det
        s32[_C2_32 * _CHUNK + i], s32[_DET_32 * _CHUNK + i] = np.float32(c2), np.float32(det)
        s32[_LAMBDA_32 * _CHUNK + i] = 0.0
        usable = spread & (n >= min_points) & (s[_PZ * _CHUNK + i] > 0.0)
        s[_USABLE * _CHUNK + i] = 1.0 if usable else 0.0
    for _ in range(_ROOT_STEPS):
        for i in range(_CHUNK):
            step = _halley_step(
                s32[_LAMBDA_32 * _CHUNK + i], s32[_C2_32 * _CHUNK + i], s32[_DET_32 * _CHUNK + i]
            )
            s32[_LAMBDA_32 * _CHUNK + i] -= step
            s32[_STEP_32 * _CHUNK + i] = step
    pending = 0
    for i in range(_CHUNK):
        c2, det = s[_C2 * _CHUNK + i], s[_DET * _CHUNK + i]
        positive = det > 0.0
        lam = _newton_polish(np.float64(s32[_LAMBDA_32 * _CHUNK + i]), c2, det)
        s[_LAMBDA * _CHUNK + i] = lam if positive else 0.0
        late = positive & (-s32[_STEP_32 * _CHUNK + i] > _ROOT_TOLERANCE) & (s[_USABLE * _CHUNK + i] > 0.0)
        s[_LATE * _CHUNK + i] = 1.0 if late else 0.0
        pending += late
    for i in range(_CHUNK if pending else 0):
        if s[_LATE * _CHUNK + i] > 0.0:
            s[_LAMBDA * _CHUNK + i] = _trigonometric_root(s[_C2 * _CHUNK + i], s[_DET * _CHUNK + i])
    for i in range(_CHUNK):
        nx, ny, nz, kappa, cos, ok = _oriented_normal(
            s[_A00 * _CHUNK + i],
            s[_A01 * _CHUNK + i],
            s[_A02 * _CHUNK + i],
            s[_A11 * _CHUNK + i],
            s[_A12 * _CHUNK + i],
            s[_A22 * _CHUNK + i],
            s[_C2 * _CHUNK + i],
            s[_LAMBDA * _CHUNK + i],
            s[_USABLE * _CHUNK + i] > 0.0,
            s[_PX * _CHUNK + i],
            s[_PY * _CHUNK + i],
            s[_PZ * _CHUNK + i],
        )
        s[_NX * _CHUNK + i], s[_NY * _CHUNK + i], s[_NZ * _CHUNK + i] = nx, ny, nz
        s[_KAPPA * _CHUNK + i], s[_COS * _CHUNK + i] = kappa, cos
        s[_OK * _CHUNK + i] = 1.0 if ok else 0.0


@numba.njit(**_JIT)
def _store_chunk(s, v, u0, m, normals, curvature, valid, cosine):
    block = normals[v, u0 : u0 + m]
    for i in range(m):
        block[i, 0] = s[_NX * _CHUNK + i]
        block[i, 1] = s[_NY * _CHUNK + i]
        block[i, 2] = s[_NZ * _CHUNK + i]
    row = curvature[v, u0 : u0 + m]
    for i in range(m):
        row[i] = s[_KAPPA * _CHUNK + i]
    row = cosine[v, u0 : u0 + m]
    for i in range(m):
        row[i] = s[_COS * _CHUNK + i]
    flags = valid[v, u0 : u0 + m]
    for i in range(m):
        flags[i] = s[_OK * _CHUNK + i] > 0.0


@numba.njit(**_JIT)
def _window_band(depth, xn, yn, half, min_points, ref, v0, v1, points, normals, curvature, valid, cosine):
    """Window-mode geometry of rows [v0, v1): the column sums over the k rows around the
    current row change by one entering and one leaving row."""
    height, width = depth.shape
    k = 2 * half + 1
    columns = np.zeros((10, width + 2 * half))
    scratch = np.empty(_SCRATCH_ROWS * _CHUNK)
    scratch32 = np.empty(_SCRATCH32_ROWS * _CHUNK, dtype=np.float32)
    first = max(v0 - half, 0)
    for r in range(v0 - half, v1 + half):
        entering = r if 0 <= r < height else -1
        leaving = r - k if r - k >= first else -1
        _update_columns(depth, xn, yn, ref, entering, leaving, half, columns)
        v = r - half
        if v >= v0:
            _store_points(depth, xn, yn, v, points)
            for u0 in range(0, width, _CHUNK):
                m = min(_CHUNK, width - u0)
                _load_window_sums(columns, half, u0, m, scratch)
                _load_points(depth, xn, yn, v, u0, m, scratch)
                _solve_chunk(scratch, scratch32, min_points)
                _store_chunk(scratch, v, u0, m, normals, curvature, valid, cosine)


@numba.njit(**_JIT, parallel=True)
def _window_bands(depth, xn, yn, half, min_points, ref, bands, points, normals, curvature, valid, cosine):
    for b in numba.prange(bands.shape[0]):
        _window_band(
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


# ----------------------------------------------------------------------------- radius mode
#: Coordinate given to pixels without depth in radius mode: no point is within ρ of it.
_FAR = 1e30


@numba.njit(**_JIT)
def _radius_planes(depth, xn, yn):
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


@numba.njit(**_INLINE)
def _masked_moments(x, y, z, px, py, pz, r2):
    """The ten moments of d = q − p if ‖d‖² ≤ r2, else zeros (no branch)."""
    dx, dy, dz = x - px, y - py, z - pz
    inside = dx * dx + dy * dy + dz * dz <= r2
    dx = dx if inside else 0.0
    dy = dy if inside else 0.0
    dz = dz if inside else 0.0
    return (1.0 if inside else 0.0), dx, dy, dz, dx * dx, dx * dy, dx * dz, dy * dy, dy * dz, dz * dz


@numba.njit(**dict(_JIT, fastmath={"contract", "reassoc"}))  # reassoc: vectorised sums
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


@numba.njit(**_JIT)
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
    for i in range(_CHUNK):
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
        s[_N * _CHUNK + i], s[_SX * _CHUNK + i], s[_SY * _CHUNK + i], s[_SZ * _CHUNK + i] = n, m1x, m1y, m1z
        s[_SXX * _CHUNK + i], s[_SXY * _CHUNK + i], s[_SXZ * _CHUNK + i] = sxx, sxy, sxz
        s[_SYY * _CHUNK + i], s[_SYZ * _CHUNK + i], s[_SZZ * _CHUNK + i] = syy, syz, szz


@numba.njit(**_JIT)
def _radius_band(
    planes, depth, xn, yn, radius, fx, fy, min_points, v0, v1, points, normals, curvature, valid, cosine
):
    """Radius-mode geometry of rows [v0, v1), a chunk of pixels at a time."""
    width = depth.shape[1]
    scratch = np.empty(_SCRATCH_ROWS * _CHUNK)
    scratch32 = np.empty(_SCRATCH32_ROWS * _CHUNK, dtype=np.float32)
    for v in range(v0, v1):
        _store_points(depth, xn, yn, v, points)
        for u0 in range(0, width, _CHUNK):
            m = min(_CHUNK, width - u0)
            _radius_sums(planes, radius, fx, fy, v, u0, m, scratch)
            _load_points(depth, xn, yn, v, u0, m, scratch)
            _solve_chunk(scratch, scratch32, min_points)
            _store_chunk(scratch, v, u0, m, normals, curvature, valid, cosine)


@numba.njit(**_JIT, parallel=True)
def _radius_bands(
    planes, depth, xn, yn, radius, fx, fy, min_points, bands, points, normals, curvature, valid, cosine
):
    for b in numba.prange(bands.shape[0]):
        _radius_band(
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


# ----------------------------------------------------------------------------- view cosine
@numba.njit(**_JIT)
def _view_cosine_power(normals, points, valid, power):
    """|nᵀp|/‖p‖ to ``power`` for normals that come without their cosines."""
    height, width = valid.shape
    out = np.zeros((height, width), dtype=np.float32)
    for v in range(height):
        for u in range(width):
            if not valid[v, u]:
                continue
            px, py, pz = points[v, u, 0], points[v, u, 1], points[v, u, 2]
            dot = abs(normals[v, u, 0] * px + normals[v, u, 1] * py + normals[v, u, 2] * pz)
            out[v, u] = min(dot / math.sqrt(px * px + py * py + pz * pz), 1.0) ** power
    return out
