"""Completion by plain interpolation of the sparse points (no use of the image)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import Delaunay, QhullError

from .registry import check_inputs, register_backend

__all__ = ["NearestBackend", "LinearBackend", "nearest_fill"]


def nearest_fill(sparse: np.ndarray) -> np.ndarray:
    """(H, W) float32: every pixel takes the value of its nearest positive pixel (Euclidean)."""
    _, (rows, cols) = ndimage.distance_transform_edt(sparse <= 0, return_indices=True)
    return sparse[rows, cols]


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
    Sparse pixels keep their values. Cost: a Delaunay triangulation of K points plus a point
    location per pixel; ≈ 0.3–0.4 s at 640×480 for K ≤ 500.
    """

    name = "linear"

    def complete(self, rgb, sparse, intrinsics=None) -> np.ndarray:
        _, sparse = check_inputs(rgb, sparse)
        dense = nearest_fill(sparse)
        rows, cols = np.nonzero(sparse > 0)
        if rows.size < 3:
            return dense
        try:
            triangulation = Delaunay(np.column_stack([rows, cols]).astype(np.float64))
        except QhullError:  # all points on one line: no triangle to interpolate in
            return dense
        h, w = sparse.shape
        pixels = np.mgrid[0:h, 0:w].reshape(2, -1).T.astype(np.float64)
        simplex = triangulation.find_simplex(pixels)
        inside = np.flatnonzero(simplex >= 0)
        # Barycentric coordinates from the affine map scipy stores per triangle.
        transform = triangulation.transform[simplex[inside]]
        first_two = np.einsum("nij,nj->ni", transform[:, :2], pixels[inside] - transform[:, 2])
        weights = np.column_stack([first_two, 1.0 - first_two.sum(axis=1)])
        corners = sparse[rows, cols].astype(np.float64)[triangulation.simplices[simplex[inside]]]
        dense.ravel()[inside] = (weights * corners).sum(axis=1)
        return dense
