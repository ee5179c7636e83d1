"""A rendered scene: ray-cast depth, normals, materials and labels, and a shaded RGB image."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..errors import ConfigError
from ..geometry import pixel_rays
from ..intrinsics import Intrinsics
from .raycast import Hits, cast_rays, hits_by_primitive
from .surfaces import GLASS, METAL
from .transforms import affine

__all__ = ["Scene", "render_scene"]


@dataclass
class Scene:
    """A rendered synthetic RGB-D frame and the geometry it came from.

    Attributes
    ----------
    rgb : (H, W, 3) uint8 sRGB image.
    depth : (H, W) float32 true depth (camera z) in metres; every pixel hits something (> 0).
    normals : (H, W, 3) float32 true unit normals, camera frame, facing the camera.
    material : (H, W) uint8 material id (:data:`~geosparse.scenes.MATERIAL_NAMES`).
    labels : (H, W) uint16 semantic class id (:data:`~geosparse.scenes.LABEL_NAMES`).
    intrinsics : :class:`~geosparse.Intrinsics` of the image (with width/height).
    primitive_index : (H, W) int32 index into ``primitives`` of the surface seen.
    primitives : the scene's primitives (world frame).
    camera_rotation : (3, 3) world-from-camera rotation; camera_position : (3,) world.
    light : (3,) world position of the point light.
    seed : the seed it was generated from.
    """

    rgb: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    material: np.ndarray
    labels: np.ndarray
    intrinsics: Intrinsics
    primitive_index: np.ndarray
    primitives: list
    camera_rotation: np.ndarray
    camera_position: np.ndarray
    light: np.ndarray
    seed: int | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth.shape

    def cast(self, origin, q, *, see_through_glass: bool = False) -> Hits:
        """:func:`cast_rays` against this scene's primitives (origin and q in the camera frame)."""
        return cast_rays(
            self.primitives,
            np.asarray(origin, float),
            q,
            self.camera_rotation,
            self.camera_position,
            see_through_glass=see_through_glass,
        )

    def pixel_q(self) -> np.ndarray:
        """(H·W, 2) normalised image coordinates of every pixel centre, row-major."""
        h, w = self.shape
        xn, yn = pixel_rays(h, w, self.intrinsics)
        return np.stack(np.broadcast_arrays(xn, yn), axis=-1).reshape(-1, 2)


def render_scene(
    primitives,
    intrinsics: Intrinsics,
    camera_rotation: np.ndarray,
    camera_position: np.ndarray,
    light: np.ndarray,
    *,
    rng: np.random.Generator | None = None,
    seed: int | None = None,
) -> Scene:
    """Ray-cast and shade a set of primitives seen by a pinhole camera.

    ``intrinsics`` must carry width and height. ``rng`` adds sensor noise to the RGB image
    (none without it).
    """
    if intrinsics.width is None or intrinsics.height is None:
        raise ConfigError("render_scene needs intrinsics with width and height")
    h, w = intrinsics.height, intrinsics.width
    rotation = np.asarray(camera_rotation, float)
    position = np.asarray(camera_position, float)
    xn, yn = pixel_rays(h, w, intrinsics)
    q = np.stack(np.broadcast_arrays(xn, yn), axis=-1).reshape(-1, 2)
    hits = cast_rays(primitives, np.zeros(3), q, rotation, position)
    if np.any(hits.index < 0):
        raise ConfigError("some camera rays hit nothing; the camera must be inside a closed room")
    colour = _shade(primitives, hits, q, rotation, position, light)
    glass = np.flatnonzero(hits.material == GLASS)
    if glass.size:
        behind = cast_rays(primitives, np.zeros(3), q[glass], rotation, position, see_through_glass=True)
        seen = _shade(primitives, behind, q[glass], rotation, position, light)
        # Glass transmits most light: a faint tint and its own highlight over what is behind it.
        colour[glass] = 0.7 * seen + 0.3 * colour[glass]
    if rng is not None:
        colour = colour + rng.normal(0.0, 0.008, colour.shape)
    srgb = np.clip(colour, 0.0, 1.0) ** (1 / 2.2)
    return Scene(
        rgb=(srgb * 255 + 0.5).astype(np.uint8).reshape(h, w, 3),
        depth=hits.t.astype(np.float32).reshape(h, w),
        normals=hits.normals.astype(np.float32).reshape(h, w, 3),
        material=hits.material.astype(np.uint8).reshape(h, w),
        labels=hits.label.astype(np.uint16).reshape(h, w),
        intrinsics=intrinsics,
        primitive_index=hits.index.astype(np.int32).reshape(h, w),
        primitives=list(primitives),
        camera_rotation=rotation,
        camera_position=position,
        light=np.asarray(light, float),
        seed=seed,
    )


def _shade(primitives, hits: Hits, q, rotation, position, light) -> np.ndarray:
    """(N, 3) float64 linear RGB: albedo × (ambient + Lambert point light) + metal highlights."""
    points_w = affine(hits.points, rotation.T, position)
    albedo = np.zeros((len(hits.t), 3))
    for i, sel in hits_by_primitive(hits.index):
        prim = primitives[i]
        albedo[sel] = prim.texture.albedo(prim.texture_coords(points_w[sel]))
    normals_w = affine(hits.normals, rotation.T)
    light = np.asarray(light, dtype=np.float64)
    return _shade_kernel(
        albedo, points_w, normals_w, light, np.asarray(position, float), hits.material == METAL
    )


@numba.njit(cache=True, parallel=True)
def _shade_kernel(albedo, points, normals, light, eye, metal):
    """Linear RGB of ambient + Lambert point light with distance falloff; Blinn–Phong on metal."""
    n = points.shape[0]
    out = np.empty((n, 3))
    for i in numba.prange(n):
        lx = light[0] - points[i, 0]
        ly = light[1] - points[i, 1]
        lz = light[2] - points[i, 2]
        dist = math.sqrt(lx * lx + ly * ly + lz * lz)
        lx /= dist
        ly /= dist
        lz /= dist
        lambert = max(0.0, normals[i, 0] * lx + normals[i, 1] * ly + normals[i, 2] * lz)
        gain = 0.22 + 1.1 * lambert / (1.0 + (dist / 4.0) ** 2)
        spec = 0.0
        if metal[i]:
            ex = eye[0] - points[i, 0]
            ey = eye[1] - points[i, 1]
            ez = eye[2] - points[i, 2]
            e = math.sqrt(ex * ex + ey * ey + ez * ez)
            hx, hy, hz = lx + ex / e, ly + ey / e, lz + ez / e
            h = math.sqrt(hx * hx + hy * hy + hz * hz)
            c = (normals[i, 0] * hx + normals[i, 1] * hy + normals[i, 2] * hz) / h
            spec = 0.9 * max(0.0, c) ** 60
        for j in range(3):
            out[i, j] = albedo[i, j] * gain + spec
    return out
