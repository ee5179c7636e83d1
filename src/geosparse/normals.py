"""PCA surface normals and curvature of a depth map (METHOD §2, steps 1–3).

For every pixel i with depth, the neighbours N(i) are the valid pixels of a k×k window
centred on i (window mode) or the valid pixels whose points lie within a metric radius ρ of
p_i (radius mode). With μ the neighbours' mean and C = (1/|N|) Σ (p_j − μ)(p_j − μ)ᵀ, the
eigenvalues λ1 ≤ λ2 ≤ λ3 give the normal n = v1 and the curvature κ = λ1 / (λ1 + λ2 + λ3);
n is flipped so that nᵀp < 0 (it faces the camera).

Window mode sums the ten moments (count, Σp, Σppᵀ) with separable running sums, so its cost
does not depend on k; the 3×3 eigenproblem is solved in closed form (trigonometric
eigenvalues, eigenvector from cross products of the rows of C − λ1·I). Both run as numba
kernels parallel over image rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numba
import numpy as np

from .backprojection import backproject
from .errors import ConfigError
from .options import ODD, POSITIVE, Range, check_fields
from .validation import as_depth, check_intrinsics

__all__ = [
    "SurfaceNormals", "estimate_normals", "NormalOptions", "DEFAULT_NORMALS", "DEGENERACY_RATIO", "MAX_RADIUS_M",
    "check_window_fits",
]

#: Largest radius (metres) of radius mode: a neighbourhood a metre across is no longer a patch
#: of one surface in an RGB-D frame, and the candidates it spans grow with the radius squared.
MAX_RADIUS_M = 1.0

#: A neighbourhood whose second eigenvalue is below this fraction of the largest one is
#: (numerically) a line or a single point: it defines no plane and gets no normal.
DEGENERACY_RATIO = 1e-9


@dataclass(frozen=True)
class NormalOptions:
    """How the neighbourhood N(i) of a pixel is chosen (METHOD §2, step 2).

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

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape

    def view_cosine(self, power: float = 1.0) -> np.ndarray:
        """(H, W) float32 ``|nᵀv|^power`` with v = p/‖p‖ the unit viewing ray; 0 where not valid."""
        return _view_cosine_power(self.normals, self.points, self.valid, float(power))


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
    if options.radius is None:
        check_window_fits(options.window, depth.shape)
    points = backproject(depth, intr)
    valid_depth = depth > 0
    if options.radius is None:
        out = _window_pca(points, valid_depth, options.window // 2, options.min_points)
    else:
        fmax = max(intr.fx, intr.fy)
        out = _radius_pca(points, valid_depth, options.radius, fmax, options.min_points)
    normals, curvature, valid = out
    return SurfaceNormals(normals, curvature, valid, points, options)


def check_window_fits(window: int, shape: tuple[int, ...]) -> None:
    """:class:`ConfigError` for a window beyond 2·max(H, W) − 1 pixels, from where on every
    window holds the whole image: it would only cost memory (window rows of running sums)."""
    height, width = shape[-2:]
    largest = 2 * max(height, width) - 1
    if window > largest:
        raise ConfigError(
            f"window {window} is too large for the {width}x{height} image: a window of {largest} "
            "already holds the whole image from every pixel; use a small odd window such as 5 or 7"
        )


# ----------------------------------------------------------------------------- kernels
@numba.njit(cache=True)
def _view_cosine_power(normals, points, valid, power):
    # serial: ≈ 0.5 ms at 640×480, less than waking a thread pool on a busy machine
    height, width = valid.shape
    out = np.zeros((height, width), dtype=np.float32)
    for v in range(height):
        for u in range(width):
            if not valid[v, u]:
                continue
            px, py, pz = points[v, u, 0], points[v, u, 1], points[v, u, 2]
            dot = abs(normals[v, u, 0] * px + normals[v, u, 1] * py + normals[v, u, 2] * pz)
            cos = min(dot / math.sqrt(px * px + py * py + pz * pz), 1.0)
            if power == 1.0:
                out[v, u] = cos
            elif power == 2.0:
                out[v, u] = cos * cos
            else:
                out[v, u] = cos**power
    return out


@numba.njit(cache=True)
def _covariance(n, m1x, m1y, m1z, sxx, sxy, sxz, syy, syz, szz):
    """The six entries of C = E[ppᵀ] − μμᵀ from the count, sums and sums of products."""
    inv = 1.0 / n
    mx, my, mz = m1x * inv, m1y * inv, m1z * inv
    return (sxx * inv - mx * mx, sxy * inv - mx * my, sxz * inv - mx * mz,
            syy * inv - my * my, syz * inv - my * mz, szz * inv - mz * mz)


@numba.njit(cache=True)
def _invariants(a00, a01, a02, a11, a12, a22):
    """trace, sum of principal 2×2 minors, determinant: f(λ) = λ³ − tr·λ² + c2·λ − det."""
    trace = a00 + a11 + a22
    c2 = a00 * a11 - a01 * a01 + a00 * a22 - a02 * a02 + a11 * a22 - a12 * a12
    det = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)
    return trace, c2, det


#: Halley steps taken before falling back to the trigonometric formula, and the step size
#: (relative to the trace) below which the root counts as converged: Halley converges
#: cubically, so the error left after such a step is far below float64 resolution.
_ROOT_STEPS = 5
_ROOT_TOLERANCE = 1e-6


@numba.njit(cache=True)
def _halley_step(lam, trace, c2, det):
    """One Halley step toward the smallest root of f; 0 where it cannot be taken.

    All roots of f are real and ≥ 0, so the iteration started at 0 climbs to λ1 from
    below, in 3–5 steps on surface patches: much cheaper than acos and cos.
    """
    f = ((lam - trace) * lam + c2) * lam - det
    df = (3.0 * lam - 2.0 * trace) * lam + c2
    denominator = 2.0 * df * df - f * (6.0 * lam - 2.0 * trace)
    return 2.0 * f * df / denominator if denominator > 0.0 else 0.0


@numba.njit(cache=True)
def _smallest_root_trigonometric(trace, c2, det):
    """Smallest eigenvalue by the trigonometric solution of the cubic (any eigengap)."""
    q = trace / 3.0
    p = math.sqrt(max(q * q - c2 / 3.0, 0.0))
    if p <= 0.0:
        return q
    r = (q * q * q - 0.5 * q * c2 + 0.5 * det) / (p * p * p)
    r = min(1.0, max(-1.0, r))
    return max(q + 2.0 * p * math.cos(math.acos(r) / 3.0 + 2.0 * math.pi / 3.0), 0.0)


@numba.njit(cache=True)
def _smallest_root(trace, c2, det):
    """λ1 of a positive semi-definite 3×3 matrix from its invariants."""
    if not (det > 0.0):
        return 0.0
    lam = 0.0
    for _ in range(_ROOT_STEPS):
        step = _halley_step(lam, trace, c2, det)
        lam -= step
        if -step <= _ROOT_TOLERANCE * trace:
            return lam
    return _smallest_root_trigonometric(trace, c2, det)


@numba.njit(cache=True)
def _eigenvector(a00, a01, a02, a11, a12, a22, trace, c2, lam1):
    """Unit eigenvector of λ1 and the curvature λ1/tr; ok False if no plane is spanned.

    The rows of C − λ1·I span the plane orthogonal to v1, so the largest of their cross
    products (the columns of its adjugate) is v1. λ2 and λ3 solve x² − (tr − λ1)·x +
    (c2 − λ1·(tr − λ1)) = 0.
    """
    rest = trace - lam1
    prod = c2 - lam1 * rest
    lam3 = 0.5 * (rest + math.sqrt(max(rest * rest - 4.0 * prod, 0.0)))
    if not (trace > 0.0) or rest - lam3 <= DEGENERACY_RATIO * lam3:
        return 0.0, 0.0, 0.0, 0.0, False
    r0x, r0y, r0z = a00 - lam1, a01, a02
    r1x, r1y, r1z = a01, a11 - lam1, a12
    r2x, r2y, r2z = a02, a12, a22 - lam1
    c0x, c0y, c0z = r0y * r1z - r0z * r1y, r0z * r1x - r0x * r1z, r0x * r1y - r0y * r1x
    c1x, c1y, c1z = r0y * r2z - r0z * r2y, r0z * r2x - r0x * r2z, r0x * r2y - r0y * r2x
    c2x, c2y, c2z = r1y * r2z - r1z * r2y, r1z * r2x - r1x * r2z, r1x * r2y - r1y * r2x
    d0 = c0x * c0x + c0y * c0y + c0z * c0z
    d1 = c1x * c1x + c1y * c1y + c1z * c1z
    d2 = c2x * c2x + c2y * c2y + c2z * c2z
    if d0 >= d1 and d0 >= d2:
        vx, vy, vz, d = c0x, c0y, c0z, d0
    elif d1 >= d2:
        vx, vy, vz, d = c1x, c1y, c1z, d1
    else:
        vx, vy, vz, d = c2x, c2y, c2z, d2
    if not (d > 0.0):
        return 0.0, 0.0, 0.0, 0.0, False
    s = 1.0 / math.sqrt(d)
    return vx * s, vy * s, vz * s, lam1 / trace, True


@numba.njit(cache=True)
def _pca_from_moments(n, m1x, m1y, m1z, sxx, sxy, sxz, syy, syz, szz, min_points):
    """(nx, ny, nz, curvature, ok) of one neighbourhood from its moments."""
    if n < min_points:
        return 0.0, 0.0, 0.0, 0.0, False
    a00, a01, a02, a11, a12, a22 = _covariance(n, m1x, m1y, m1z, sxx, sxy, sxz, syy, syz, szz)
    trace, c2, det = _invariants(a00, a01, a02, a11, a12, a22)
    return _eigenvector(a00, a01, a02, a11, a12, a22, trace, c2, _smallest_root(trace, c2, det))


@numba.njit(cache=True)
def _mean_valid_point(points, valid):
    """Mean of the valid points, float64 (3,); the moments are taken about it for accuracy."""
    height, width = valid.shape
    sx = sy = sz = 0.0
    n = 0
    for v in range(height):
        for u in range(width):
            if valid[v, u]:
                sx += points[v, u, 0]
                sy += points[v, u, 1]
                sz += points[v, u, 2]
                n += 1
    ref = np.zeros(3)
    if n > 0:
        ref[0], ref[1], ref[2] = sx / n, sy / n, sz / n
    return ref


@numba.njit(cache=True)
def _orient_and_store(normals, curvature, ok, v, u, nx, ny, nz, kappa, px, py, pz):
    if nx * px + ny * py + nz * pz > 0.0:
        nx, ny, nz = -nx, -ny, -nz
    normals[v, u, 0] = nx
    normals[v, u, 1] = ny
    normals[v, u, 2] = nz
    curvature[v, u] = kappa
    ok[v, u] = True


_COLUMN_BLOCK = 64


def _window_pca(points, valid, half, min_points):
    ref = _mean_valid_point(points, valid)
    return _window_pca_kernel(points, valid, half, min_points, ref, _COLUMN_BLOCK)


@numba.njit(cache=True)
def _row_moments(points, valid, ref, v, u0, u1, half, prefix, out):
    """Moments (about ``ref``) of row ``v`` summed over each 1×(2h+1) window, u in [u0, u1)."""
    width = valid.shape[1]
    lo = max(u0 - half, 0)
    hi = min(u1 + half, width)
    for c in range(10):
        prefix[0, c] = 0.0
    for u in range(lo, hi):
        i = u - lo
        for c in range(10):
            prefix[i + 1, c] = prefix[i, c]
        if valid[v, u]:
            x = points[v, u, 0] - ref[0]
            y = points[v, u, 1] - ref[1]
            z = points[v, u, 2] - ref[2]
            prefix[i + 1, 0] += 1.0
            prefix[i + 1, 1] += x
            prefix[i + 1, 2] += y
            prefix[i + 1, 3] += z
            prefix[i + 1, 4] += x * x
            prefix[i + 1, 5] += x * y
            prefix[i + 1, 6] += x * z
            prefix[i + 1, 7] += y * y
            prefix[i + 1, 8] += y * z
            prefix[i + 1, 9] += z * z
    for u in range(u0, u1):
        a = max(u - half, 0) - lo
        b = min(u + half + 1, width) - lo
        for c in range(10):
            out[u - u0, c] = prefix[b, c] - prefix[a, c]


@numba.njit(cache=True, parallel=True)
def _window_pca_kernel(points, valid, half, min_points, ref, block):
    """PCA of every k×k window from running sums of the ten moments.

    Each thread owns a block of columns and walks down the image, keeping the row-window
    sums of the last k rows in a ring buffer; the k×k sums are a running total of them.
    """
    height, width = valid.shape
    k = 2 * half + 1
    normals = np.zeros((height, width, 3), dtype=np.float32)
    curvature = np.zeros((height, width), dtype=np.float32)
    ok = np.zeros((height, width), dtype=np.bool_)
    n_blocks = (width + block - 1) // block
    for b in numba.prange(n_blocks):
        u0 = b * block
        u1 = min(u0 + block, width)
        bw = u1 - u0
        acc = np.zeros((bw, 10), dtype=np.float64)
        ring = np.zeros((k, bw, 10), dtype=np.float64)
        prefix = np.empty((bw + 2 * half + 1, 10), dtype=np.float64)
        cov = np.empty((9, bw), dtype=np.float64)
        roots = np.empty((2, bw), dtype=np.float64)
        for r in range(height + half):
            slot = r % k
            if r >= k:
                for i in range(bw):
                    for c in range(10):
                        acc[i, c] -= ring[slot, i, c]
            if r < height:
                _row_moments(points, valid, ref, r, u0, u1, half, prefix, ring[slot])
                for i in range(bw):
                    for c in range(10):
                        acc[i, c] += ring[slot, i, c]
            else:
                ring[slot] = 0.0
            v = r - half
            if v >= 0:
                _pca_row(acc, points, valid, v, u0, min_points, cov, roots, normals, curvature, ok)
    return normals, curvature, ok


@numba.njit(cache=True)
def _pca_row(acc, points, valid, v, u0, min_points, cov, roots, normals, curvature, ok):
    """PCA of the windows of one row segment, the root finding vectorised across pixels.

    The Halley steps and the eigenvectors are computed for every pixel of the segment in
    loops without early exits, so the compiler can vectorise them; pixels whose last Halley
    step was not yet small get the trigonometric root instead, and only valid pixels are
    stored. ``cov`` is scratch space: covariance and invariants, then the results.
    """
    bw = acc.shape[0]
    for i in range(bw):
        n = acc[i, 0]
        if n < min_points:
            n = 1.0  # placeholder moments; such pixels are skipped below
        a00, a01, a02, a11, a12, a22 = _covariance(
            n, acc[i, 1], acc[i, 2], acc[i, 3], acc[i, 4], acc[i, 5], acc[i, 6], acc[i, 7], acc[i, 8], acc[i, 9]
        )
        trace, c2, det = _invariants(a00, a01, a02, a11, a12, a22)
        cov[0, i], cov[1, i], cov[2, i], cov[3, i], cov[4, i], cov[5, i] = a00, a01, a02, a11, a12, a22
        cov[6, i], cov[7, i], cov[8, i] = trace, c2, det
        roots[0, i] = 0.0
    for _ in range(_ROOT_STEPS):
        for i in range(bw):
            step = _halley_step(roots[0, i], cov[6, i], cov[7, i], cov[8, i])
            roots[0, i] -= step
            roots[1, i] = step
    for i in range(bw):
        if cov[8, i] > 0.0 and -roots[1, i] > _ROOT_TOLERANCE * cov[6, i]:
            roots[0, i] = _smallest_root_trigonometric(cov[6, i], cov[7, i], cov[8, i])
    for i in range(bw):  # every pixel, so that this loop, too, has no early exit
        lam1 = roots[0, i] if cov[8, i] > 0.0 else 0.0
        nx, ny, nz, kappa, good = _eigenvector(
            cov[0, i], cov[1, i], cov[2, i], cov[3, i], cov[4, i], cov[5, i], cov[6, i], cov[7, i], lam1
        )
        cov[0, i], cov[1, i], cov[2, i], cov[3, i] = nx, ny, nz, kappa
        cov[4, i] = 1.0 if good else 0.0
    for i in range(bw):
        u = u0 + i
        if valid[v, u] and acc[i, 0] >= min_points and cov[4, i] > 0.0:
            _orient_and_store(normals, curvature, ok, v, u, cov[0, i], cov[1, i], cov[2, i], cov[3, i],
                              points[v, u, 0], points[v, u, 1], points[v, u, 2])


def _radius_pca(points, valid, radius, fmax, min_points):
    return _radius_pca_kernel(points.astype(np.float64), valid, radius, fmax, min_points)


@numba.njit(cache=True, parallel=True)
def _radius_pca_kernel(points, valid, radius, fmax, min_points):
    """PCA over the valid points within ``radius`` of each point.

    A point q with ‖q − p‖ ≤ ρ projects at most f·ρ·‖p‖ / (p_z·(p_z − ρ)) pixels from p
    along either image axis, so that half-width (capped at the image) holds every
    neighbour. Moments are accumulated relative to p for numerical accuracy.
    """
    height, width = valid.shape
    normals = np.zeros((height, width, 3), dtype=np.float32)
    curvature = np.zeros((height, width), dtype=np.float32)
    ok = np.zeros((height, width), dtype=np.bool_)
    r2 = radius * radius
    for v in numba.prange(height):
        for u in range(width):
            if not valid[v, u]:
                continue
            px, py, pz = points[v, u, 0], points[v, u, 1], points[v, u, 2]
            if pz > radius:
                norm = math.sqrt(px * px + py * py + pz * pz)
                reach = fmax * radius * norm / (pz * (pz - radius))
                half = int(min(math.ceil(reach), max(height, width)))
            else:
                half = max(height, width)
            n = 0.0
            m1x = m1y = m1z = 0.0
            sxx = sxy = sxz = syy = syz = szz = 0.0
            for vv in range(max(v - half, 0), min(v + half + 1, height)):
                for uu in range(max(u - half, 0), min(u + half + 1, width)):
                    if not valid[vv, uu]:
                        continue
                    dx = points[vv, uu, 0] - px
                    dy = points[vv, uu, 1] - py
                    dz = points[vv, uu, 2] - pz
                    if dx * dx + dy * dy + dz * dz > r2:
                        continue
                    n += 1.0
                    m1x += dx
                    m1y += dy
                    m1z += dz
                    sxx += dx * dx
                    sxy += dx * dy
                    sxz += dx * dz
                    syy += dy * dy
                    syz += dy * dz
                    szz += dz * dz
            nx, ny, nz, kappa, good = _pca_from_moments(
                n, m1x, m1y, m1z, sxx, sxy, sxz, syy, syz, szz, min_points
            )
            if good:
                _orient_and_store(normals, curvature, ok, v, u, nx, ny, nz, kappa, px, py, pz)
    return normals, curvature, ok
