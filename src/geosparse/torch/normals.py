"""Batched PCA normals and curvature in torch, on CPU or CUDA (docs/method.md, The sampler).

Exactly the window-mode definitions of :func:`geosparse.estimate_normals`: the neighbours of
a pixel are the valid pixels of the k×k window centred on it (clipped at the image border),
the centre must be valid and there must be at least ``min_points`` neighbours; a
neighbourhood with ``λ2 ≤ DEGENERACY_RATIO·λ3`` spans no plane and gets no normal.

Inputs and outputs are float32, but the moments, the covariance and the eigen-decomposition
(the NumPy kernel's formulas, vectorised) are computed in float64. Box-filter moments are
differences of running sums, and float32 cannot hold them: over a VGA image the sums of
squares reach ~10³ m² while the covariance of a 5×5 window on a wall 2 m away is ~10⁻⁵ m²,
so float32 loses the normal entirely (measured on the real frames: errors up to 90°, and
0.01–0.4 % of the pixels change validity); and the degeneracy threshold 1e-9 lies below
float32's resolution (ε ≈ 1.2e-7). In float64, with the points centred on each image's mean
valid point as the NumPy path does, the results agree with the NumPy path to rounding.

On CPU the batch is processed one image at a time and the eigen-decomposition in chunks of
pixels, to keep the temporaries in cache; on CUDA the whole batch at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from ..geometry import DEFAULT_NORMALS
from ..geometry.pca import DEGENERACY_RATIO, ROOT_STEPS, ROOT_TOLERANCE
from ._checks import BatchIntrinsics, as_depth_batch, check_window, intrinsics_batch

__all__ = ["BatchNormals", "estimate_normals", "backproject", "window_moments", "solve_moments", "CPU_CHUNK"]

_COMPUTE = torch.float64
#: pixels per eigen-decomposition step on CPU: its ~100 temporaries stay in cache, and each
#: operation is small enough to run on one thread (thread wake-ups cost more than they save)
CPU_CHUNK = 2048


@dataclass(frozen=True)
class BatchNormals:
    """Per-pixel PCA geometry of a batch of depth maps.

    Attributes
    ----------
    normals : (B, 3, H, W) float32 unit normals, camera frame, facing the camera (nᵀp < 0);
        0 where ``valid`` is False.
    curvature : (B, H, W) float32 λ1 / (λ1 + λ2 + λ3) in [0, 1/3]; 0 where not valid.
    valid : (B, H, W) bool, True where a normal could be estimated.
    points : (B, 3, H, W) float32 back-projected points in metres (0 where no depth).
    """

    normals: torch.Tensor
    curvature: torch.Tensor
    valid: torch.Tensor
    points: torch.Tensor

    def view_cosine(self) -> torch.Tensor:
        """(B, H, W) float32 |nᵀv| with v = p/‖p‖ the unit viewing ray; 0 where not valid."""
        norm = torch.linalg.vector_norm(self.points, dim=1)
        dot = (self.normals * self.points).sum(dim=1).abs()
        cos = torch.where(self.valid, dot / torch.where(self.valid, norm, 1.0), 0.0)
        return cos.clamp(0.0, 1.0)


def backproject(depth: torch.Tensor, intrinsics: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) float32 points ``D·K⁻¹[u, v, 1]ᵀ`` of a checked (B, H, W) depth batch.

    ``intrinsics`` is the float64 (B, 4) table ``fx, fy, cx, cy``. As in
    :func:`geosparse.backproject`, the normalised ray coordinates are computed in float64,
    rounded to float32 and multiplied by the depth in float32.
    """
    _, height, width = depth.shape
    fx, fy, cx, cy = (intrinsics[:, i, None, None] for i in range(4))
    u = torch.arange(width, dtype=torch.float64, device=depth.device)[None, None, :]
    v = torch.arange(height, dtype=torch.float64, device=depth.device)[None, :, None]
    xn = ((u - cx) / fx).to(torch.float32)
    yn = ((v - cy) / fy).to(torch.float32)
    return torch.stack((xn * depth, yn * depth, depth), dim=1)


@torch.no_grad()
def estimate_normals(
    depth: torch.Tensor,
    intrinsics: BatchIntrinsics,
    *,
    window: int = DEFAULT_NORMALS.window,
    min_points: int = DEFAULT_NORMALS.min_points,
) -> BatchNormals:
    """PCA normals and curvature of every pixel of a batch of depth maps (window mode).

    Parameters
    ----------
    depth : (B, H, W) float tensor, metres, on CPU or CUDA; 0, NaN and inf are "no
        measurement". Negative values raise :class:`~geosparse.errors.InvalidDepthError`.
    intrinsics : one :class:`~geosparse.Intrinsics`, a list of B of them, or a (B, 4)
        tensor ``fx, fy, cx, cy`` (pixels).
    window : odd k ≥ 3, the k×k window, at most 2·max(H, W) − 1; the cost does not depend on it.
    min_points : a pixel with fewer valid neighbours (itself included) gets no normal.

    Returns
    -------
    :class:`BatchNormals` on the device of ``depth`` (no autograd graph).

    Examples
    --------
    >>> import torch
    >>> from geosparse import Intrinsics
    >>> from geosparse.torch import estimate_normals
    >>> depth = torch.full((2, 4, 5), 2.0)  # a batch of two walls 2 m away
    >>> geo = estimate_normals(depth, Intrinsics(2.0, 2.0, 2.0, 1.5))
    >>> geo.normals.shape, geo.normals[0, :, 1, 2].tolist(), bool(geo.valid.all())
    (torch.Size([2, 3, 4, 5]), [-0.0, -0.0, -1.0], True)
    """
    depth = as_depth_batch(depth, allow_nonfinite=True)
    table = intrinsics_batch(intrinsics, depth)
    check_window(window, min_points, tuple(depth.shape))
    points = backproject(depth, table)
    # On CPU one image at a time keeps the float64 moments (80 bytes a pixel) small.
    step = 1 if depth.device.type == "cpu" else depth.shape[0]
    parts = [
        _normals_of(chunk, depth_chunk > 0, window // 2, int(min_points))
        for chunk, depth_chunk in zip(points.split(step), depth.split(step), strict=True)
    ]
    normals, curvature, valid = (torch.cat(items) for items in zip(*parts, strict=True))
    return BatchNormals(normals, curvature, valid, points)


def _normals_of(points: torch.Tensor, valid_depth: torch.Tensor, half: int, min_points: int):
    """Normals (B, 3, H, W), curvature (B, H, W) and validity (B, H, W) of a sub-batch."""
    batch, _, height, width = points.shape
    moments = window_moments(points, valid_depth, half).flatten(1)
    # only pixels with depth and enough neighbours need the eigen-decomposition
    candidates = (valid_depth.flatten() & (moments[0] >= min_points)).nonzero()[:, 0]
    size = batch * height * width
    selected = moments[:, candidates]
    selected_points = points.permute(1, 0, 2, 3).flatten(1)[:, candidates].to(_COMPUTE)
    count = candidates.numel()
    found_normals = torch.empty(3, count, dtype=torch.float32, device=points.device)
    found_curvature = torch.empty(count, dtype=torch.float32, device=points.device)
    found_valid = torch.empty(count, dtype=torch.bool, device=points.device)
    step = CPU_CHUNK if points.device.type == "cpu" else max(count, 1)
    for start in range(0, count, step):
        part = slice(start, start + step)
        normal, kappa, ok = solve_moments(selected[:, part])
        # orientation: the normal faces the camera, nᵀp < 0
        facing = (normal * selected_points[:, part]).sum(dim=0) > 0
        normal = torch.where(facing, -normal, normal)
        found_normals[:, part] = torch.where(ok, normal, 0.0)
        found_curvature[part] = torch.where(ok, kappa, 0.0)
        found_valid[part] = ok
    normals = torch.zeros(3, size, dtype=torch.float32, device=points.device)
    curvature = torch.zeros(size, dtype=torch.float32, device=points.device)
    valid = torch.zeros(size, dtype=torch.bool, device=points.device)
    normals[:, candidates] = found_normals
    curvature[candidates] = found_curvature
    valid[candidates] = found_valid
    return (
        normals.view(3, batch, height, width).permute(1, 0, 2, 3),
        curvature.view(batch, height, width),
        valid.view(batch, height, width),
    )


def window_moments(points: torch.Tensor, valid: torch.Tensor, half: int) -> torch.Tensor:
    """(10, B, H, W) float64 window sums of count, Σq and Σqqᵀ (xx, xy, xz, yy, yz, zz).

    q are the points relative to each image's mean valid point, which keeps the running
    sums small compared with what they are differenced to.
    """
    weight = valid.to(_COMPUTE)[:, None]
    p = points.to(_COMPUTE) * weight
    count = weight.sum(dim=(2, 3), keepdim=True)
    mean = p.sum(dim=(2, 3), keepdim=True) / count.clamp(min=1.0)
    x, y, z = ((p - mean) * weight).unbind(1)
    weight = weight[:, 0]
    moments = torch.stack((weight, x, y, z, x * x, x * y, x * z, y * y, y * z, z * z))
    return _box_sum(_box_sum(moments, half, dim=3), half, dim=2)


def _box_sum(values: torch.Tensor, half: int, dim: int) -> torch.Tensor:
    """Sums over the window [i − half, i + half] ∩ [0, n) along ``dim``, via running sums.

    With the running sum C padded by half + 1 zeros in front and half copies of its last
    value behind, the clipped window sum of i is ``C'[i + 2·half + 1] − C'[i]``.
    """
    n = values.shape[dim]
    running = values.cumsum(dim)
    front = torch.zeros_like(running.narrow(dim, 0, 1)).expand_as(running.narrow(dim, 0, 1))
    back = running.narrow(dim, n - 1, 1)
    padded = torch.cat([front] * (half + 1) + [running] + [back] * half, dim=dim)
    return padded.narrow(dim, 2 * half + 1, n) - padded.narrow(dim, 0, n)


def solve_moments(moments: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Normal (3, M), curvature (M,) and validity (M,) from (10, M) float64 window moments
    (count, Σx, Σy, Σz, Σxx, Σxy, Σxz, Σyy, Σyz, Σzz); the normal is not yet oriented.

    The formulas of :mod:`geosparse.geometry.pca`, vectorised: the covariance n²·C = n·Σppᵀ −
    Σp·Σpᵀ divided by its trace (:func:`~geosparse.geometry.pca.normalised_covariance`), λ1 the
    smallest root of λ³ − λ² + c2·λ − det by ROOT_STEPS Halley steps from 0 (in float64; the
    trigonometric root where the last step was not yet small), a plane unless
    λ2 ≤ DEGENERACY_RATIO·λ3 (tested on the invariants as
    :func:`~geosparse.geometry.pca.oriented_normal` does), and the eigenvector of λ1 the largest
    cross product of two rows of C − λ1·I (the first of the largest).
    """
    n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz = moments
    m00, m01, m02 = n * sxx - sx * sx, n * sxy - sx * sy, n * sxz - sx * sz
    m11, m12, m22 = n * syy - sy * sy, n * syz - sy * sz, n * szz - sz * sz
    trace = m00 + m11 + m22
    spread = trace > 0
    inv = torch.where(spread, 1.0 / torch.where(spread, trace, 1.0), 0.0)
    a00, a01, a02, a11, a12, a22 = (m * inv for m in (m00, m01, m02, m11, m12, m22))
    c2 = a00 * a11 - a01 * a01 + a00 * a22 - a02 * a02 + a11 * a22 - a12 * a12
    det = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)

    lam1 = _smallest_root(torch.ones_like(c2), c2, det)
    rest = 1.0 - lam1
    prod = c2 - lam1 * rest
    ratio = DEGENERACY_RATIO
    planar = prod * ((1.0 + ratio) * (1.0 + ratio)) > ratio * rest * rest

    r00, r11, r22 = a00 - lam1, a11 - lam1, a22 - lam1
    # cross products of rows (0, 1), (0, 2), (1, 2) of C − λ1·I
    c0 = (a01 * a12 - a02 * r11, a02 * a01 - r00 * a12, r00 * r11 - a01 * a01)
    c1 = (a01 * r22 - a02 * a12, a02 * a02 - r00 * r22, r00 * a12 - a01 * a02)
    c2_ = (r11 * r22 - a12 * a12, a12 * a02 - a01 * r22, a01 * a12 - r11 * a02)
    d0, d1, d2 = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2] for c in (c0, c1, c2_))
    take0 = (d0 >= d1) & (d0 >= d2)
    take1 = ~take0 & (d1 >= d2)
    d = torch.where(take0, d0, torch.where(take1, d1, d2))
    vector = torch.stack(
        [torch.where(take0, x0, torch.where(take1, x1, x2)) for x0, x1, x2 in zip(c0, c1, c2_, strict=True)]
    )
    ok = spread & planar & (d > 0)
    normal = vector * torch.rsqrt(torch.where(ok, d, 1.0))
    return normal, lam1, ok


def _smallest_root(trace: torch.Tensor, c2: torch.Tensor, det: torch.Tensor) -> torch.Tensor:
    """λ1 ≥ 0 of positive semi-definite 3×3 matrices from their invariants; 0 where det ≤ 0."""
    lam = torch.zeros_like(trace)
    step = torch.zeros_like(trace)
    for _ in range(ROOT_STEPS):
        f = ((lam - trace) * lam + c2) * lam - det
        df = (3.0 * lam - 2.0 * trace) * lam + c2
        denominator = 2.0 * df * df - f * (6.0 * lam - 2.0 * trace)
        usable = denominator > 0
        step = torch.where(usable, 2.0 * f * df / torch.where(usable, denominator, 1.0), 0.0)
        lam = lam - step
    positive = det > 0
    unconverged = positive & (-step > ROOT_TOLERANCE * trace)
    lam = torch.where(unconverged, _smallest_root_trigonometric(trace, c2, det), lam)
    return torch.where(positive, lam, 0.0)


def _smallest_root_trigonometric(trace: torch.Tensor, c2: torch.Tensor, det: torch.Tensor) -> torch.Tensor:
    """Smallest eigenvalue by the trigonometric solution of the cubic (any eigengap)."""
    q = trace / 3.0
    p = torch.sqrt((q * q - c2 / 3.0).clamp(min=0.0))
    spread = p > 0
    safe_p = torch.where(spread, p, 1.0)
    r = ((q * q * q - 0.5 * q * c2 + 0.5 * det) / (safe_p * safe_p * safe_p)).clamp(-1.0, 1.0)
    root = (q + 2.0 * p * torch.cos(torch.acos(r) / 3.0 + 2.0 * math.pi / 3.0)).clamp(min=0.0)
    return torch.where(spread, root, q)
