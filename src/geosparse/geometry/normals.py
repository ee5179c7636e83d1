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

The kernels are in :mod:`.window` and :mod:`.radius`, over the shared PCA layer :mod:`.pca`:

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
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..intrinsics import Intrinsics, IntrinsicsLike
from ..options import ODD, POSITIVE, Range, check_fields
from ..validation import as_depth, check_intrinsics
from .backprojection import pixel_rays
from .pca import DEGENERACY_RATIO, JIT, reference_point
from .radius import radius_band, radius_bands, radius_planes
from .window import window_band, window_bands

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

        Examples
        --------
        >>> import numpy as np
        >>> from geosparse import Intrinsics
        >>> depth = np.full((4, 5), 2.0, np.float32)  # a wall 2 m in front of the camera
        >>> intr = Intrinsics(fx=2.0, fy=2.0, cx=2.0, cy=1.5)
        >>> from geosparse import estimate_normals
        >>> estimate_normals(depth, intr).view_cosine(2.0)[1, 2].round(4)  # cos² θ, p = (0, -0.5, 2)
        np.float32(0.9412)
        """
        power = float(power)
        if self._cosine is None:
            return view_cosine_power(self.normals, self.points, self.valid, power)
        return self._cosine**power  # ndarray's fast paths for 1 (a copy) and 2 (a square)


def estimate_normals(
    depth: ArrayLike,
    intrinsics: IntrinsicsLike,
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

    Examples
    --------
    >>> import numpy as np
    >>> from geosparse import Intrinsics
    >>> depth = np.full((4, 5), 2.0, np.float32)  # a wall 2 m in front of the camera
    >>> intr = Intrinsics(fx=2.0, fy=2.0, cx=2.0, cy=1.5)
    >>> from geosparse import estimate_normals
    >>> geo = estimate_normals(depth, intr)
    >>> bool(geo.valid.all()), geo.normals[1, 2].tolist(), float(geo.curvature.max())
    (True, [-0.0, -0.0, -1.0], 0.0)
    >>> geo.view_cosine()[0, 0].round(4)  # |nᵀp|/‖p‖ of the corner: 2 / ‖(-2, -1.5, 2)‖
    np.float32(0.6247)
    """
    depth = as_depth(depth, allow_nonfinite=True)
    intr = check_intrinsics(intrinsics, depth)
    options = NormalOptions(window, radius, min_points)
    height, width = depth.shape
    xn, yn = float32_rays(depth.shape, intr)
    if options.radius is None:
        check_window_fits(options.window, depth.shape)
        ref = reference_point(depth, xn, yn)
        args: tuple = (depth, xn, yn, options.window // 2, options.min_points, ref)
        kernels = (window_band, window_bands)
    else:
        planes = radius_planes(depth, xn, yn)
        args = (planes, depth, xn, yn, options.radius, intr.fx, intr.fy, options.min_points)
        kernels = (radius_band, radius_bands)
    out = _allocate(height, width)
    bands = _row_bands(height)
    if bands.shape[0] == 1:
        kernels[0](*args, 0, height, *out)
    else:
        kernels[1](*args, bands, *out)
    points, normals, curvature, valid, cosine = out
    return SurfaceNormals(normals, curvature, valid, points, options, cosine)


def float32_rays(shape: tuple[int, int], intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(W,) and (H,) float32 normalised image coordinates (u − cx)/fx and (v − cy)/fy of
    :func:`~geosparse.geometry.backprojection.pixel_rays`: in float32, as backproject() multiplies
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
    arrays: list[np.ndarray] = []
    start = 0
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


@numba.njit(**JIT)
def view_cosine_power(normals, points, valid, power):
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
