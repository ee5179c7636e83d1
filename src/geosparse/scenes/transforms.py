"""Rigid transforms of the scenes: rows of points times a matrix, yaw and camera rotations."""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["affine", "yaw_matrix", "camera_rotation"]


@numba.njit(cache=True)
def _affine_kernel(v, matrix, offset):
    """(N, 3) float64 ``v @ matrix + offset`` (NumPy's (N,3)@(3,3) is slow for tall arrays)."""
    out = np.empty((v.shape[0], 3))
    for i in range(v.shape[0]):
        for j in range(3):
            out[i, j] = v[i, 0] * matrix[0, j] + v[i, 1] * matrix[1, j] + v[i, 2] * matrix[2, j] + offset[j]
    return out


def affine(v: np.ndarray, matrix: np.ndarray, offset=None) -> np.ndarray:
    """(N, 3) float64 rows ``v`` (N, 3) times ``matrix`` (3, 3), plus ``offset`` (3,) if given."""
    v = np.ascontiguousarray(v, dtype=np.float64)
    offset = np.zeros(3) if offset is None else np.asarray(offset, dtype=np.float64)
    return _affine_kernel(v, np.ascontiguousarray(matrix, dtype=np.float64), offset)


def yaw_matrix(yaw: float) -> np.ndarray:
    """(3, 3) rotation by ``yaw`` radians about the vertical (world z) axis."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def camera_rotation(yaw: float, pitch: float, roll: float = 0.0) -> np.ndarray:
    """World-from-camera rotation of a camera looking along ``(sin yaw, cos yaw)`` on the floor,
    tilted down by ``pitch`` and rolled by ``roll`` about its optical axis (radians)."""
    forward = np.array([math.sin(yaw) * math.cos(pitch), math.cos(yaw) * math.cos(pitch), -math.sin(pitch)])
    right = np.array([math.cos(yaw), -math.sin(yaw), 0.0])
    down = np.cross(forward, right)
    cr, sr = math.cos(roll), math.sin(roll)
    right, down = cr * right + sr * down, -sr * right + cr * down
    return np.stack([right, down, forward], axis=1)
