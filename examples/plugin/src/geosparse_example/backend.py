"""``idw``: inverse-distance weighting of the nearest sparse points, a backend in a dozen lines.

geosparse's backend contract: a factory (here the class) whose annotated keyword parameters are
the backend's options, building an object with ``name`` and ``complete(rgb, sparse, intrinsics)``
taking (H, W, 3) uint8 RGB and (H, W) float32 sparse metres (0 = none) and returning (H, W)
float32 dense metres.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from scipy.spatial import cKDTree

from geosparse.options import POSITIVE, Range


class InverseDistance:
    """Every pixel gets the mean of its ``neighbours`` nearest sparse depths, weighted by
    1 / distance^``power`` (pixels); a sparse pixel keeps its own depth."""

    name = "idw"

    def __init__(
        self,
        neighbours: Annotated[int, Range(1)] = 4,
        power: Annotated[float, POSITIVE] = 2.0,
    ):
        self.neighbours, self.power = neighbours, power

    def complete(self, rgb, sparse, intrinsics=None) -> np.ndarray:
        rows, cols = np.nonzero(sparse)
        points = np.column_stack([rows, cols]).astype(np.float64)
        k = min(self.neighbours, len(points))
        grid = np.indices(sparse.shape).reshape(2, -1).T.astype(np.float64)
        distance, index = cKDTree(points).query(grid, k=k)
        distance, index = distance.reshape(len(grid), k), index.reshape(len(grid), k)
        values = sparse[rows, cols].astype(np.float64)[index]
        weights = 1.0 / np.maximum(distance, 1e-12) ** self.power
        dense = (weights * values).sum(axis=1) / weights.sum(axis=1)
        return dense.reshape(sparse.shape).astype(np.float32)
