"""Random materials and textures of a room's surfaces: paint, floors, wood, fabric, metal, glass."""

from __future__ import annotations

import numpy as np

from .surfaces import DARK, GLASS, MATTE, METAL
from .textures import Texture

__all__ = ["paint", "floor_texture", "fabric", "pick_material", "surface_texture"]


def paint(rng) -> Texture:
    """Wall paint: a pale noise or stripe texture."""
    base = rng.uniform(0.55, 0.9, 3)
    kind = "stripes" if rng.random() < 0.2 else "noise"
    return Texture(
        kind,
        tuple(base),
        tuple(base * rng.uniform(0.8, 0.95)),
        float(rng.uniform(0.15, 0.6)),
        axis=int(rng.integers(2)),
        seed=int(rng.integers(1 << 30)),
    )


def floor_texture(rng) -> Texture:
    """Wooden planks (60 %) or tiles."""
    if rng.random() < 0.6:
        wood = np.array([0.55, 0.36, 0.2]) * rng.uniform(0.7, 1.3)
        return Texture(
            "planks",
            tuple(np.clip(wood, 0, 1)),
            tuple(np.clip(wood * 0.6, 0, 1)),
            float(rng.uniform(0.12, 0.2)),
            axis=int(rng.integers(2)),
            seed=int(rng.integers(1 << 30)),
        )
    tile = rng.uniform(0.4, 0.85, 3)
    return Texture("checker", tuple(tile), tuple(tile * 0.75), float(rng.uniform(0.3, 0.6)))


def _wood(rng, axis: int = 0) -> Texture:
    wood = np.clip(np.array([0.6, 0.42, 0.25]) * rng.uniform(0.6, 1.3), 0, 1)
    return Texture(
        "planks",
        tuple(wood),
        tuple(wood * 0.7),
        float(rng.uniform(0.08, 0.2)),
        axis=axis,
        seed=int(rng.integers(1 << 30)),
    )


def fabric(rng, dark: bool) -> Texture:
    """Blotchy fabric, dark or of a random mid colour."""
    c = rng.uniform(0.03, 0.1, 3) if dark else rng.uniform(0.2, 0.8, 3)
    return Texture("noise", tuple(c), tuple(c * 0.7), 0.05, seed=int(rng.integers(1 << 30)))


def pick_material(rng, p_dark=0.2, p_metal=0.1, p_glass=0.0) -> int:
    """A material id: dark, metal or glass with the given probabilities, else matte."""
    u = rng.random()
    if u < p_dark:
        return DARK
    if u < p_dark + p_metal:
        return METAL
    if u < p_dark + p_metal + p_glass:
        return GLASS
    return MATTE


def surface_texture(rng, material: int, axis: int = 0) -> Texture:
    """A texture that suits ``material``: dark fabric, metal, a glass tint; wood or fabric if matte."""
    if material == DARK:
        return fabric(rng, dark=True)
    if material == METAL:
        c = rng.uniform(0.45, 0.75) * np.array([1.0, 1.0, 1.05])
        return Texture(
            "noise",
            tuple(np.clip(c, 0, 1)),
            tuple(np.clip(c * 0.85, 0, 1)),
            0.3,
            seed=int(rng.integers(1 << 30)),
        )
    if material == GLASS:
        return Texture("solid", (0.75, 0.85, 0.85))
    if rng.random() < 0.5:
        return _wood(rng, axis)
    return fabric(rng, dark=False)
