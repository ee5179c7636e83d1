"""A random furnished room seen from inside: :func:`generate_scene`."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ..intrinsics import Intrinsics
from .appearance import floor_texture, paint
from .furnishing import furnish
from .primitives import Plane
from .render import Scene, render_scene
from .surfaces import LABEL_IDS, MATTE
from .textures import Texture
from .transforms import camera_rotation

__all__ = ["generate_scene", "room_planes"]


def room_planes(size, rng: np.random.Generator) -> list[Plane]:
    """The six inward-facing planes of the room [0, Lx] × [0, Ly] × [0, Hz]."""
    lx, ly, hz = size
    wall_tex = paint(rng)
    floor_tex = floor_texture(rng)
    ceiling_tex = Texture(
        "noise", (0.92, 0.92, 0.9), (0.85, 0.85, 0.84), 0.5, seed=int(rng.integers(1 << 30))
    )
    wall = LABEL_IDS["wall"]
    return [
        Plane(np.array([0.0, 0, 0]), np.array([0.0, 0, 1]), LABEL_IDS["floor"], MATTE, floor_tex),
        Plane(np.array([0.0, 0, hz]), np.array([0.0, 0, -1]), LABEL_IDS["ceiling"], MATTE, ceiling_tex),
        Plane(np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), wall, MATTE, wall_tex),
        Plane(np.array([lx, 0, 0]), np.array([-1.0, 0, 0]), wall, MATTE, paint(rng)),
        Plane(np.array([0.0, 0, 0]), np.array([0.0, 1, 0]), wall, MATTE, wall_tex),
        Plane(np.array([0.0, ly, 0]), np.array([0.0, -1, 0]), wall, MATTE, paint(rng)),
    ]


def generate_scene(seed: int, *, width: int = 640, height: int = 480, intrinsics=None) -> Scene:
    """A random furnished room seen from inside, rendered exactly.

    Parameters
    ----------
    seed : int, the scene's identity (same seed and size → identical arrays).
    width, height : image size in pixels.
    intrinsics : camera intrinsics or a spec for :meth:`Intrinsics.parse`; default: the NYU
        Depth v2 colour camera, resized to ``width`` × ``height``.

    Returns
    -------
    :class:`Scene` with rgb (H, W, 3) uint8, depth (H, W) float32 m, normals (H, W, 3)
    float32, material (H, W) uint8, labels (H, W) uint16, and the geometry behind them.
    """
    if int(width) != width or int(height) != height or width < 8 or height < 8:
        raise ConfigError(f"scene size must be integers of at least 8x8 pixels, got {width}x{height}")
    if intrinsics is None:
        intr = Intrinsics.preset("nyu").resized(int(width), int(height))
    else:
        intr = Intrinsics.parse(intrinsics)
        if intr.width is None:
            intr = intr.with_size(int(width), int(height))
        intr.check_image((height, width))
    rng = np.random.default_rng(seed)
    room = (rng.uniform(3.5, 7.0), rng.uniform(3.5, 7.0), rng.uniform(2.4, 3.0))
    lx, ly, hz = room
    cam = np.array([rng.uniform(0.3, 0.7) * lx, rng.uniform(0.3, 1.0), rng.uniform(1.0, 1.6)])
    yaw = rng.uniform(-0.5, 0.5)
    pitch = rng.uniform(0.08, 0.4)
    roll = rng.uniform(-0.05, 0.05)
    hfov = 2 * math.atan(intr.width / 2 / intr.fx)
    prims = room_planes(room, rng) + furnish(rng, room, cam[:2], yaw, hfov)
    light = np.array([rng.uniform(0.25, 0.75) * lx, rng.uniform(0.25, 0.75) * ly, hz - 0.05])
    return render_scene(prims, intr, camera_rotation(yaw, pitch, roll), cam, light, rng=rng, seed=seed)
