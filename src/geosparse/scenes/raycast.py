"""Exact ray casting: the first hit of each ray of a bundle among a scene's primitives."""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .primitives import MIN_HIT_DEPTH, Plane
from .surfaces import GLASS
from .transforms import affine

__all__ = ["Hits", "cast_rays", "hits_by_primitive"]


@dataclass
class Hits:
    """First hits of a bundle of N rays (camera frame).

    t : (N,) float64 depth along the camera z axis from the rays' origin (inf: no hit).
    index : (N,) int64 index of the primitive hit (−1: none).
    normals : (N, 3) float64 unit normals in the camera frame, facing the ray's origin.
    points : (N, 3) float64 hit points in the camera frame.
    material, label : (N,) int64 ids of the primitive hit (−1 / 0 where none).
    """

    t: np.ndarray
    index: np.ndarray
    normals: np.ndarray
    points: np.ndarray
    material: np.ndarray
    label: np.ndarray


def cast_rays(
    primitives,
    origin: np.ndarray,
    q: np.ndarray,
    rotation: np.ndarray,
    position: np.ndarray,
    *,
    see_through_glass: bool = False,
) -> Hits:
    """Exact first hits of rays ``origin + t·(qx, qy, 1)`` (camera frame) with the primitives.

    Parameters
    ----------
    primitives : sequence of :class:`Plane`, :class:`Box`, :class:`Cylinder`, :class:`Sphere`.
    origin : (3,) ray origin, camera frame, metres.
    q : (N, 2) normalised image coordinates of the rays relative to ``origin``.
    rotation, position : world-from-camera rotation (3, 3) and camera centre (3,) in the world.
    see_through_glass : ignore primitives of material :data:`GLASS` (what lies behind glass).

    A primitive is only tested against the rays inside the image-space bounding box of its
    corners, which keeps the cost proportional to the pixels each object covers.
    """
    q = np.asarray(q, dtype=np.float64)
    origin = np.asarray(origin, dtype=np.float64)
    n = len(q)
    dirs_cam = np.concatenate([q, np.ones((n, 1))], axis=1)
    dirs = affine(dirs_cam, rotation.T)
    origin_w = position + rotation @ origin
    usable = [i for i, p in enumerate(primitives) if not (see_through_glass and p.material == GLASS)]
    planes = [i for i in usable if isinstance(primitives[i], Plane)]
    best_t, best_i = _cast_planes(
        [primitives[i] for i in planes], np.array(planes, dtype=np.int64), origin_w, dirs
    )
    for i in usable:
        prim = primitives[i]
        if isinstance(prim, Plane):
            continue
        rays = _rays_in_bounds(prim, q, origin_w, rotation)
        if rays is None:
            continue
        t = prim.intersect(origin_w, dirs[rays])
        closer = t < best_t[rays]
        best_t[rays[closer]] = t[closer]
        best_i[rays[closer]] = i
    return _surface_at_hits(primitives, best_t, best_i, origin, dirs_cam, rotation, position)


@numba.njit(cache=True, parallel=True)
def _nearest_plane(dirs, normals, offsets, eps):
    """Nearest front-side hit of rays (origin at 0, ``dirs`` (N, 3)) with planes ``n·x = offset``."""
    n = dirs.shape[0]
    best_t = np.full(n, np.inf)
    best_k = np.full(n, -1, dtype=np.int64)
    for i in numba.prange(n):
        for k in range(normals.shape[0]):
            denom = dirs[i, 0] * normals[k, 0] + dirs[i, 1] * normals[k, 1] + dirs[i, 2] * normals[k, 2]
            if denom < 0:
                t = offsets[k] / denom
                if eps < t < best_t[i]:
                    best_t[i] = t
                    best_k[i] = k
    return best_t, best_k


def _cast_planes(planes: list, ids: np.ndarray, origin_w: np.ndarray, dirs: np.ndarray):
    """Nearest hit among one-sided planes, all at once: (N,) t (inf: none) and (N,) index."""
    n = len(dirs)
    if not planes:
        return np.full(n, np.inf), np.full(n, -1, dtype=np.int64)
    normals = np.stack([p.normal for p in planes]).astype(np.float64)
    offsets = np.array([float((p.point - origin_w) @ p.normal) for p in planes])
    best_t, nearest = _nearest_plane(dirs, normals, offsets, MIN_HIT_DEPTH)
    return best_t, np.where(nearest >= 0, ids[nearest], -1)


def _rays_in_bounds(prim, q: np.ndarray, origin_w: np.ndarray, rotation: np.ndarray):
    """Indices of the rays that may hit ``prim`` (None: no ray can)."""
    corners = prim.corners()
    local = (corners - origin_w) @ rotation  # camera-oriented frame at the ray origin
    z = local[:, 2]
    if np.all(z <= 0):
        return None
    if np.any(z <= 1e-3):
        return np.arange(len(q))
    qx = local[:, 0] / z
    qy = local[:, 1] / z
    inside = (q[:, 0] >= qx.min()) & (q[:, 0] <= qx.max()) & (q[:, 1] >= qy.min()) & (q[:, 1] <= qy.max())
    rays = np.flatnonzero(inside)
    return rays if rays.size else None


def hits_by_primitive(index: np.ndarray):
    """(value, positions) for each value ≥ 0 of an int array, in increasing order of value."""
    # int16 keys sort in linear time (radix sort); scenes have far fewer primitives
    order = np.argsort(index.astype(np.int16), kind="stable")
    values = index[order]
    starts = np.flatnonzero(np.r_[True, values[1:] != values[:-1]])
    ends = np.r_[starts[1:], len(values)]
    for start, end in zip(starts, ends, strict=True):
        if values[start] >= 0:
            yield int(values[start]), order[start:end]


def _surface_at_hits(primitives, t, index, origin, dirs_cam, rotation, position) -> Hits:
    n = len(t)
    points = origin + np.where(np.isfinite(t), t, 0.0)[:, None] * dirs_cam
    normals = np.zeros((n, 3))
    material = np.full(n, -1, dtype=np.int64)
    label = np.zeros(n, dtype=np.int64)
    points_w = affine(points, rotation.T, position)
    for i, sel in hits_by_primitive(index):
        prim = primitives[i]
        normals[sel] = prim.normal_at(points_w[sel])
        material[sel] = prim.material
        label[sel] = prim.label
    normals = affine(normals, rotation)
    # Face the ray origin (the camera sees the outside of closed primitives anyway; this
    # only matters for rays grazing an edge, where the face test is ambiguous).
    facing = np.einsum("ij,ij->i", normals, dirs_cam) > 0
    normals[facing] *= -1
    return Hits(t, index, normals, points, material, label)
