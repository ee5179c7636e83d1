"""Procedural textures: albedo as a function of a surface's texture coordinates (metres)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["Texture", "value_noise"]


@dataclass(frozen=True)
class Texture:
    """Procedural albedo as a function of a primitive's texture coordinates (metres).

    kind : ``"solid"``; ``"noise"`` (value noise, blotchy paint/fabric); ``"stripes"`` (bands
        of ``colour``/``colour2`` along ``axis``, width ``scale``); ``"planks"`` (bands along
        ``axis`` each with its own shade, plus grain: wood floors and table tops);
        ``"checker"`` (cubes of side ``scale``: tiles); ``"books"`` (bands along ``axis``
        with random colours from a palette seeded by ``seed``).
    colour, colour2 : linear RGB in [0, 1].
    """

    kind: str = "solid"
    colour: tuple[float, float, float] = (0.7, 0.7, 0.7)
    colour2: tuple[float, float, float] = (0.4, 0.4, 0.4)
    scale: float = 0.2
    axis: int = 0
    seed: int = 0

    def albedo(self, coords: np.ndarray) -> np.ndarray:
        """(N, 3) float32 linear RGB albedo at (N, 3) texture coordinates in metres."""
        c1 = np.asarray(self.colour, dtype=np.float32)
        c2 = np.asarray(self.colour2, dtype=np.float32)
        if self.kind == "solid":
            return np.broadcast_to(c1, coords.shape).astype(np.float32)
        if self.kind == "noise":
            mix = value_noise(coords / self.scale, self.seed)
            mix = 0.65 * mix + 0.35 * value_noise(coords / (0.2 * self.scale), self.seed + 1)
            return _lerp(c1, c2, mix)
        band = np.floor(coords[:, self.axis] / self.scale)
        if self.kind == "stripes":
            return _lerp(c1, c2, (band % 2).astype(np.float32))
        if self.kind == "checker":
            parity = np.floor(coords / self.scale).sum(axis=1) % 2
            return _lerp(c1, c2, parity.astype(np.float32))
        if self.kind == "planks":
            shade = _hash_unit(band.astype(np.int64), 0, 0, self.seed)
            others = [a for a in range(3) if a != self.axis]
            grain = value_noise(
                np.stack([coords[:, others[0]] * 40.0, coords[:, others[1]] * 2.0, band], axis=1),
                self.seed + 7,
            )
            return _lerp(c1, c2, 0.7 * shade + 0.3 * grain)
        if self.kind == "books":
            palette = np.array(
                [
                    [0.55, 0.1, 0.1],
                    [0.1, 0.2, 0.5],
                    [0.8, 0.7, 0.3],
                    [0.15, 0.4, 0.2],
                    [0.9, 0.9, 0.85],
                    [0.3, 0.15, 0.05],
                    [0.05, 0.05, 0.05],
                ],
                dtype=np.float32,
            )
            pick = (_hash_unit(band.astype(np.int64), 1, 2, self.seed) * len(palette)).astype(np.int64)
            return palette[np.minimum(pick, len(palette) - 1)]
        raise ConfigError(f"unknown texture kind {self.kind!r}")


def _lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=np.float32)[:, None]
    return (a * (1 - t) + b * t).astype(np.float32)


def _hash_unit(ix: np.ndarray, iy, iz, seed: int) -> np.ndarray:
    """Deterministic pseudo-random float64 in [0, 1) per integer lattice point."""
    mixed_seed = np.uint64((int(seed) * 0x27D4EB2F165667C5) & 0xFFFFFFFFFFFFFFFF)
    h = (
        np.asarray(ix, dtype=np.int64).astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)
        ^ np.asarray(iy, dtype=np.int64).astype(np.uint64) * np.uint64(0xC2B2AE3D27D4EB4F)
        ^ np.asarray(iz, dtype=np.int64).astype(np.uint64) * np.uint64(0x165667B19E3779F9)
        ^ mixed_seed
    )
    # splitmix64 finaliser: every input bit affects every output bit.
    h ^= h >> np.uint64(30)
    h *= np.uint64(0xBF58476D1CE4E5B9)
    h ^= h >> np.uint64(27)
    h *= np.uint64(0x94D049BB133111EB)
    h ^= h >> np.uint64(31)
    return (h >> np.uint64(11)).astype(np.float64) / float(1 << 53)


#: Lattice values of :func:`value_noise`, indexed by a spatial hash (cheaper than hashing
#: every corner of every pixel's cell).
_NOISE_TABLE = _hash_unit(np.arange(1 << 16), 0, 0, 12345).astype(np.float32)


def value_noise(coords: np.ndarray, seed: int) -> np.ndarray:
    """(N,) float32 smooth value noise in [0, 1] at (N, 3) lattice coordinates."""
    base = np.floor(coords)
    w = (coords - base).astype(np.float32)
    w = w * w * (3 - 2 * w)  # smoothstep: continuous gradient across cells
    ib = base.astype(np.int64)
    hx = [(ib[:, 0] + d) * 73856093 + seed * 2654435761 for d in (0, 1)]
    hy = [(ib[:, 1] + d) * 19349663 for d in (0, 1)]
    hz = [(ib[:, 2] + d) * 83492791 for d in (0, 1)]
    out = np.zeros(len(coords), dtype=np.float32)
    for dx in (0, 1):
        wx = w[:, 0] if dx else 1 - w[:, 0]
        for dy in (0, 1):
            wxy = wx * (w[:, 1] if dy else 1 - w[:, 1])
            for dz in (0, 1):
                weight = wxy * (w[:, 2] if dz else 1 - w[:, 2])
                out += weight * _NOISE_TABLE[(hx[dx] ^ hy[dy] ^ hz[dz]) & 0xFFFF]
    return out
