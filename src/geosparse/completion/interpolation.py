"""Completion by plain interpolation of the sparse points (no use of the image)."""

from __future__ import annotations

import numpy as np

from ..fill import boundary_pixels, linear_fill, nearest_fill
from .registry import check_inputs, register_backend

__all__ = ["NearestBackend", "LinearBackend", "nearest_fill", "linear_fill", "boundary_pixels"]


@register_backend("nearest")
class NearestBackend:
    """Each pixel takes the depth of its nearest sparse point (Euclidean, in pixels).

    Cost: one exact Euclidean distance transform, O(H·W); ≈ 20 ms at 640×480.
    """

    name = "nearest"

    def complete(self, rgb, sparse, intrinsics=None) -> np.ndarray:
        _, sparse = check_inputs(rgb, sparse)
        return nearest_fill(sparse)


@register_backend("linear")
class LinearBackend:
    """Barycentric interpolation over the Delaunay triangulation of the sparse pixels.

    Inside the convex hull of the points each pixel is the linear blend of its triangle's three
    corners (so a plane, linear in (row, column), is recovered exactly); outside the hull, and
    when the points are too few or collinear to triangulate, the nearest sparse point is used.
    Sparse pixels keep their values. The triangles are rasterised onto the pixel grid (each
    pixel written once, by exact integer edge tests); for dense input only the points next to a
    missing pixel are triangulated (:func:`linear_fill`). Cost at 640×480 on one thread of the
    shared 2-core machine: ≈ 15 ms for K = 500 (mostly the distance transform of the outside of
    the hull), 50–100 ms for the raw depth frames of ../shared/data/rgbd (250 000–285 000
    valid pixels, 4 000–7 500 of them next to a hole), ≈ 3.5 s for 250 000 points scattered
    uniformly (200 000 next to a missing pixel: Qhull's time).
    """

    name = "linear"

    def complete(self, rgb, sparse, intrinsics=None) -> np.ndarray:
        _, sparse = check_inputs(rgb, sparse)
        return linear_fill(sparse)
