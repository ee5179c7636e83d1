"""Completion by plain interpolation of the sparse points (no use of the image)."""

from __future__ import annotations

import numpy as np

from ..fill import linear_fill, nearest_fill
from .registry import check_inputs, register_backend

__all__ = ["NearestBackend", "LinearBackend", "nearest_fill", "linear_fill"]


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
    Sparse pixels keep their values. Each hole (connected missing pixels) is triangulated from
    the points beside it alone and its triangles rasterised onto the pixel grid by exact
    integer edge tests (:func:`linear_fill`). Costs at 640×480 on one thread: docs/speed.md.
    """

    name = "linear"

    def complete(self, rgb, sparse, intrinsics=None) -> np.ndarray:
        _, sparse = check_inputs(rgb, sparse)
        return linear_fill(sparse)
