"""Checks shared by every function that takes a depth map, an RGB image or a label map."""

from __future__ import annotations

import numpy as np

from .errors import ConfigError, InvalidDepthError, InvalidImageError, Remedy, ShapeMismatchError
from .intrinsics import Intrinsics
from .limits import MAX_SEED

__all__ = ["as_depth", "valid_mask", "check_same_size", "as_rgb", "check_seed"]


def as_depth(depth, *, allow_nonfinite: bool = False, name: str = "depth") -> np.ndarray:
    """Return ``depth`` as a C-contiguous float32 (H, W) array in metres, checked.

    0 marks "no measurement". Negative values are always rejected. NaN/inf are rejected
    unless ``allow_nonfinite`` is set, in which case they count as missing (they are then
    replaced by 0 in the returned copy, never by a guessed value).

    A NumPy masked array's masked pixels count as missing (0 in the returned copy).

    Raises :class:`InvalidDepthError`.
    """
    if isinstance(depth, np.ma.MaskedArray):
        depth = np.ma.filled(depth, 0)  # what is masked is not measured
    arr = np.asarray(depth)
    if arr.ndim != 2:
        raise InvalidDepthError(f"{name} must be a 2-D (H, W) array, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise InvalidDepthError(
            f"{name} must be float metres, got dtype {arr.dtype}; convert raw sensor units "
            "first (geosparse.io.load_depth(..., scale=1000) for millimetre PNGs)"
        )
    if arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InvalidDepthError(f"{name} is empty (shape {arr.shape})")
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if arr.min() >= 0 and arr.max() < np.inf:  # the usual case in two fast reductions (NaN fails both)
        return arr
    finite = np.isfinite(arr)
    if not finite.all():
        if not allow_nonfinite:
            raise InvalidDepthError(
                f"{name} has {int((~finite).sum())} NaN/inf values; mark missing depth with 0, "
                "or pass allow_nonfinite=True to treat them as missing",
                remedies=(Remedy("pass allow_nonfinite=True", "allow_nonfinite", "pass {flag}"),),
            )
        arr = np.where(finite, arr, np.float32(0))
    if (arr < 0).any():
        raise InvalidDepthError(
            f"{name} has {int((arr < 0).sum())} negative values (min {float(arr.min()):.4g} m); "
            "depth must be >= 0 metres, with 0 for missing"
        )
    return arr


def valid_mask(depth: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels with a finite, positive depth."""
    return np.isfinite(depth) & (depth > 0)


def check_same_size(reference: np.ndarray, other: np.ndarray | None, what: str) -> None:
    """Raise :class:`ShapeMismatchError` unless ``other`` has the (H, W) of ``reference``."""
    if other is None:
        return
    if tuple(np.shape(other)[:2]) != tuple(reference.shape[:2]):
        h, w = reference.shape[:2]
        oh, ow = np.shape(other)[:2]
        raise ShapeMismatchError(
            f"{what} is {ow}x{oh} but the depth is {w}x{h}; both must have the same size"
        )


def as_rgb(rgb, depth: np.ndarray | None = None) -> np.ndarray:
    """Return ``rgb`` as a uint8 (H, W, 3) array, checked against the depth's size.

    Accepted: (H, W, 3) or (H, W, 4) (the alpha channel is dropped) or (H, W) grey (repeated
    into three channels); uint8, another integer type with every value in 0..255, or floats that
    are either in [0, 1] (scaled by 255) or in [0, 255] with a maximum above 1, then rounded.
    Anything else (NaN/inf, negative values, integers or floats beyond 255, a bool or masked
    array) raises :class:`InvalidImageError` rather than being wrapped or clipped.
    """
    if isinstance(rgb, np.ma.MaskedArray):
        raise InvalidImageError(
            "rgb is a masked array; an image has no missing pixels: pass a plain array (np.ma.getdata)"
        )
    arr = np.asarray(rgb)
    if arr.ndim == 2:
        arr = np.repeat(arr[..., None], 3, axis=2)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise ShapeMismatchError(f"rgb must be (H, W, 3), got shape {arr.shape}")
    arr = arr[..., :3]
    if arr.dtype != np.uint8:
        arr = _rgb_to_uint8(arr)
    if depth is not None:
        check_same_size(depth, arr, "rgb")
    return arr


def _rgb_to_uint8(arr: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 of integer values in 0..255 or floats in [0, 1] or [0, 255]; else refused."""
    if arr.size == 0:
        return arr.astype(np.uint8)
    if np.issubdtype(arr.dtype, np.integer) and not np.issubdtype(arr.dtype, np.bool_):
        low, high = int(arr.min()), int(arr.max())
        if low < 0 or high > 255:
            raise InvalidImageError(
                f"rgb of dtype {arr.dtype} has values from {low} to {high}; an image must be uint8 "
                "0..255 (or floats in [0, 1]): rescale it first, e.g. (rgb // 256).astype(np.uint8) "
                "for 16-bit"
            )
        return arr.astype(np.uint8)
    if not np.issubdtype(arr.dtype, np.floating):
        raise InvalidImageError(f"rgb must be uint8 0..255 (or floats in [0, 1]), got dtype {arr.dtype}")
    if not np.isfinite(arr).all():
        raise InvalidImageError(f"rgb has {int((~np.isfinite(arr)).sum())} NaN/inf values")
    low, high = float(arr.min()), float(arr.max())
    if low < 0 or high > 255:
        raise InvalidImageError(
            f"rgb has values from {low:.4g} to {high:.4g}; float images must be in [0, 1] or [0, 255]"
        )
    scale = 255.0 if high <= 1.0 else 1.0
    return np.round(arr.astype(np.float64) * scale).astype(np.uint8)


def check_intrinsics(intrinsics, depth: np.ndarray) -> Intrinsics:
    """Parse ``intrinsics`` and check that it fits the depth map's size."""
    intr = Intrinsics.parse(intrinsics)
    intr.check_image(depth.shape)
    return intr


def check_seed(seed):
    """``seed`` unchanged if NumPy can seed a generator with it and it is not negative: None,
    an integer from 0 to :data:`~geosparse.limits.MAX_SEED`, a sequence of them, or a
    :class:`numpy.random.SeedSequence`; else
    :class:`ConfigError` (a negative seed is refused rather than mapped to another number)."""
    if seed is None or isinstance(seed, np.random.SeedSequence):
        return seed
    values = seed if isinstance(seed, (list, tuple)) else [seed]
    if not values or any(
        isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or not 0 <= v <= MAX_SEED
        for v in values
    ):
        raise ConfigError(f"seed must be an integer from 0 to {MAX_SEED} (or none), got {seed!r}")
    return seed
