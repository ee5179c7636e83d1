"""Work that depends on a frame alone, done once for all the units of that frame.

The evaluation completes and measures many sparse inputs of one frame (every K, sampler and
seed) in a row; what depends only on the frame's image or ground truth (the colorization
affinities of the image, the truth's edges for the edge metrics) is computed for the first of
them and reused by the others. :class:`LastFrameCache` keeps the values computed from the last
arrays it was given, keyed by their content (a 128-bit BLAKE2 digest of their bytes, ≈ 1 ms
per megabyte), so a caller never has to say when a frame changes and a changed array is never
served stale values.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["LastFrameCache", "content_key"]


def content_key(*arrays: np.ndarray) -> tuple:
    """A key equal for arrays of equal shapes, dtypes and bytes (and, but for a BLAKE2 collision,
    only for those)."""
    digest = hashlib.blake2b(digest_size=16)
    layout = []
    for array in arrays:
        array = np.ascontiguousarray(array)
        layout.append((array.shape, array.dtype.str))
        digest.update(array.data)
    return tuple(layout), digest.digest()


class LastFrameCache:
    """Named values computed from one set of arrays, kept until other arrays come; their arrays
    are read-only."""

    def __init__(self) -> None:
        self._key: tuple | None = None
        self._values: dict[str, Any] = {}

    def get(
        self, arrays: tuple[np.ndarray, ...], name: str, make: Callable[[], Any], key: tuple | None = None
    ) -> Any:
        """The value ``name`` of ``arrays``: ``make()`` the first time, the kept one after.
        ``key``, if given, is their :func:`content_key` (saves hashing them again)."""
        key = content_key(*arrays) if key is None else key
        if key != self._key:
            self._key, self._values = key, {}
        if name not in self._values:
            self._values[name] = _read_only(make())
        return self._values[name]


def _read_only(value: Any) -> Any:
    """``value`` with its arrays (itself, or those of a tuple) made read-only: a kept value is
    shared by every caller, so none may change it."""
    for array in value if isinstance(value, tuple) else (value,):
        if isinstance(array, np.ndarray):
            array.flags.writeable = False
    return value
