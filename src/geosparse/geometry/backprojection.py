"""Back-projection of a depth map into a camera-frame point cloud."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..intrinsics import Intrinsics, IntrinsicsLike
from ..validation import as_depth, check_intrinsics

__all__ = ["backproject", "pixel_rays"]


def pixel_rays(height: int, width: int, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image coordinates of every pixel.

    Returns ``(xn, yn)``, float64 arrays of shape (1, W) and (H, 1):
    ``xn = (u − cx)/fx``, ``yn = (v − cy)/fy`` for zero-based column u and row v, so the
    viewing ray of pixel (v, u) is ``(xn[u], yn[v], 1)``.

    Examples
    --------
    >>> from geosparse import Intrinsics
    >>> from geosparse.geometry import pixel_rays
    >>> xn, yn = pixel_rays(2, 3, Intrinsics(fx=2.0, fy=2.0, cx=2.0, cy=1.5))
    >>> xn.tolist(), yn.tolist()
    ([[-1.0, -0.5, 0.0]], [[-0.75], [-0.25]])
    """
    xn = (np.arange(width, dtype=np.float64) - intrinsics.cx) / intrinsics.fx
    yn = (np.arange(height, dtype=np.float64) - intrinsics.cy) / intrinsics.fy
    return xn[None, :], yn[:, None]


def backproject(depth: ArrayLike, intrinsics: IntrinsicsLike, *, allow_nonfinite: bool = False) -> np.ndarray:
    """Back-project a depth map: ``p = D(u, v) · K⁻¹ [u, v, 1]ᵀ``.

    Parameters
    ----------
    depth : (H, W) float array, metres, 0 = missing.
    intrinsics : :class:`Intrinsics` or anything :meth:`Intrinsics.parse` takes.

    Returns
    -------
    (H, W, 3) float32 points in metres, camera frame (x right, y down, z forward).
    Pixels without depth give (0, 0, 0).

    Examples
    --------
    >>> import numpy as np
    >>> from geosparse import Intrinsics
    >>> depth = np.full((4, 5), 2.0, np.float32)  # a wall 2 m in front of the camera
    >>> intr = Intrinsics(fx=2.0, fy=2.0, cx=2.0, cy=1.5)
    >>> from geosparse import backproject
    >>> backproject(depth, intr)[0, 0].tolist()  # pixel (u, v) = (0, 0): ((0 − 2)·2/2, (0 − 1.5)·2/2, 2)
    [-2.0, -1.5, 2.0]
    """
    depth = as_depth(depth, allow_nonfinite=allow_nonfinite)
    intr = check_intrinsics(intrinsics, depth)
    height, width = depth.shape
    xn, yn = pixel_rays(height, width, intr)
    points = np.empty(depth.shape + (3,), dtype=np.float32)
    np.multiply(xn.astype(np.float32), depth, out=points[..., 0])
    np.multiply(yn.astype(np.float32), depth, out=points[..., 1])
    points[..., 2] = depth
    return points
