"""Analytic primitives of the scenes (world frame, metres): one-sided planes, oriented boxes,
vertical cylinders, spheres; each intersects rays, gives normals and texture coordinates at
points on it, and the corners of a box around it (for culling)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .surfaces import MATTE
from .textures import Texture
from .transforms import affine, yaw_matrix

__all__ = ["Plane", "Box", "slab", "Cylinder", "Sphere", "Primitive", "MIN_HIT_DEPTH"]

#: Hits closer than this (metres along z) are the surface the ray starts on, not a hit.
MIN_HIT_DEPTH = 1e-6


@dataclass(frozen=True)
class Plane:
    """One-sided infinite plane through ``point`` (3,) with unit ``normal`` (3,), world frame.

    Only rays arriving from the side ``normal`` points to hit it (the room's walls face inwards).
    """

    point: np.ndarray
    normal: np.ndarray
    label: int
    material: int = MATTE
    texture: Texture = field(default_factory=Texture)

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """(N,) ray parameters of the hits of rays ``origin + t·dirs`` (inf where none)."""
        denom = dirs @ self.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = float((self.point - origin) @ self.normal) / denom
        return np.where((denom < 0) & (t > MIN_HIT_DEPTH), t, np.inf)

    def normal_at(self, points: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.normal, points.shape)

    def texture_coords(self, points: np.ndarray) -> np.ndarray:
        return points

    def corners(self) -> None:
        return None


@dataclass(frozen=True)
class Box:
    """Oriented box: ``centre`` (3,), ``rotation`` (3, 3) world-from-local, ``half`` (3,) half sizes."""

    centre: np.ndarray
    rotation: np.ndarray
    half: np.ndarray
    label: int
    material: int = MATTE
    texture: Texture = field(default_factory=Texture)

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        o = (origin - self.centre) @ self.rotation
        d = affine(dirs, self.rotation)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t1 = (-self.half - o) * inv
            t2 = (self.half - o) * inv
        t_near = np.max(np.fmin(t1, t2), axis=1)
        t_far = np.min(np.fmax(t1, t2), axis=1)
        return np.where((t_near <= t_far) & (t_near > MIN_HIT_DEPTH), t_near, np.inf)

    def normal_at(self, points: np.ndarray) -> np.ndarray:
        local = affine(points - self.centre, self.rotation)
        face = np.argmax(np.abs(local) / self.half, axis=1)
        n_local = np.zeros_like(local)
        rows = np.arange(len(local))
        n_local[rows, face] = np.sign(local[rows, face])
        return affine(n_local, self.rotation.T)

    def texture_coords(self, points: np.ndarray) -> np.ndarray:
        return affine(points - self.centre, self.rotation, self.half)

    def corners(self) -> np.ndarray:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        return self.centre + (signs * self.half) @ self.rotation.T


def slab(centre, size, yaw: float, label: int, material: int = MATTE, texture: Texture | None = None) -> Box:
    """A box of full ``size`` (x, y, z metres) rotated by ``yaw`` radians about the vertical."""
    return Box(
        np.asarray(centre, float),
        yaw_matrix(yaw),
        np.asarray(size, float) / 2,
        label,
        material,
        texture or Texture(),
    )


@dataclass(frozen=True)
class Cylinder:
    """Vertical solid cylinder: axis through (``centre[0]``, ``centre[1]``), from z = ``centre[2]``
    to ``centre[2] + height``, radius ``radius`` (world frame, metres)."""

    centre: np.ndarray
    radius: float
    height: float
    label: int
    material: int = MATTE
    texture: Texture = field(default_factory=Texture)

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        o = origin - self.centre
        dx, dy, dz = dirs[:, 0], dirs[:, 1], dirs[:, 2]
        a = dx * dx + dy * dy
        b = 2.0 * (o[0] * dx + o[1] * dy)
        c = o[0] ** 2 + o[1] ** 2 - self.radius**2
        disc = b * b - 4 * a * c
        with np.errstate(divide="ignore", invalid="ignore"):
            t_side = (-b - np.sqrt(disc)) / (2 * a)
            z_side = o[2] + t_side * dz
            side_ok = (
                (disc >= 0) & (a > 0) & (t_side > MIN_HIT_DEPTH) & (z_side >= 0) & (z_side <= self.height)
            )
            t = np.where(side_ok, t_side, np.inf)
            for z_cap in (0.0, self.height):
                t_cap = (z_cap - o[2]) / dz
                x = o[0] + t_cap * dx
                y = o[1] + t_cap * dy
                cap_ok = (t_cap > MIN_HIT_DEPTH) & (x * x + y * y <= self.radius**2)
                t = np.where(cap_ok & (t_cap < t), t_cap, t)
        return t

    def normal_at(self, points: np.ndarray) -> np.ndarray:
        local = points - self.centre
        rho = np.hypot(local[:, 0], local[:, 1])
        to_cap = np.minimum(np.abs(local[:, 2]), np.abs(local[:, 2] - self.height))
        on_cap = to_cap < np.abs(rho - self.radius)
        n = np.zeros_like(local)
        with np.errstate(divide="ignore", invalid="ignore"):
            n[:, 0] = np.where(on_cap, 0.0, local[:, 0] / rho)
            n[:, 1] = np.where(on_cap, 0.0, local[:, 1] / rho)
        n[:, 2] = np.where(on_cap, np.where(local[:, 2] > self.height / 2, 1.0, -1.0), 0.0)
        return n

    def texture_coords(self, points: np.ndarray) -> np.ndarray:
        local = points - self.centre
        # unrolled angle × radius so stripes wrap around the mantle
        around = np.arctan2(local[:, 1], local[:, 0]) * self.radius
        return np.stack([around, local[:, 2], np.hypot(local[:, 0], local[:, 1])], axis=1)

    def corners(self) -> np.ndarray:
        r = self.radius
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (0, 1)], float)
        return self.centre + signs * np.array([r, r, self.height])


@dataclass(frozen=True)
class Sphere:
    """Solid sphere of ``radius`` around ``centre`` (3,), world frame, metres."""

    centre: np.ndarray
    radius: float
    label: int
    material: int = MATTE
    texture: Texture = field(default_factory=Texture)

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        o = origin - self.centre
        a = np.einsum("ij,ij->i", dirs, dirs)
        b = 2.0 * (dirs @ o)
        c = float(o @ o) - self.radius**2
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore"):
            t = (-b - np.sqrt(disc)) / (2 * a)
        return np.where((disc >= 0) & (t > MIN_HIT_DEPTH), t, np.inf)

    def normal_at(self, points: np.ndarray) -> np.ndarray:
        return (points - self.centre) / self.radius

    def texture_coords(self, points: np.ndarray) -> np.ndarray:
        return points - self.centre

    def corners(self) -> np.ndarray:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        return self.centre + signs * self.radius


Primitive = Plane | Box | Cylinder | Sphere
