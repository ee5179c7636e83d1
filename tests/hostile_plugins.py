"""Backends that break the contract, for the tests of plugins (loaded as ``py:FILE:NAME``).

- ``Raising``: the factory raises; ``WrongShape``: output one row short; ``WrongDtype``: float64;
  ``NaNs``: NaN at one pixel; ``Millimetres``: depth in mm; ``Slow``: sleeps ``delay`` seconds
  in ``complete``; ``Crashing``: ``complete`` raises a plain RuntimeError; ``NoComplete``: the
  factory builds an object without ``complete``.
"""

from __future__ import annotations

import time

import numpy as np
from scipy import ndimage


def _flat(sparse):
    return np.full(sparse.shape, float(sparse[sparse > 0].mean()), dtype=np.float32)


def Raising(reason: str = "no GPU here"):
    raise RuntimeError(reason)


class WrongShape:
    name = "wrong-shape"

    def complete(self, rgb, sparse, intrinsics=None):
        return _flat(sparse)[:-1]


class WrongDtype:
    name = "wrong-dtype"

    def complete(self, rgb, sparse, intrinsics=None):
        return _flat(sparse).astype(np.float64)


class NaNs:
    name = "nans"

    def complete(self, rgb, sparse, intrinsics=None):
        dense = _flat(sparse)
        dense[0, 0] = np.nan
        return dense


class Millimetres:
    name = "millimetres"

    def complete(self, rgb, sparse, intrinsics=None):
        _, (rows, cols) = ndimage.distance_transform_edt(sparse == 0, return_indices=True)
        return sparse[rows, cols] * np.float32(1000)  # the nearest fill, in millimetres


class Slow:
    name = "slow"

    def __init__(self, delay: float = 30.0):
        self.delay = delay

    def complete(self, rgb, sparse, intrinsics=None):
        end = time.monotonic() + self.delay
        while time.monotonic() < end:  # Python code, as most networks' pre- and post-processing
            time.sleep(0.01)
        return _flat(sparse)


class Crashing:
    name = "crashing"

    def complete(self, rgb, sparse, intrinsics=None):
        raise RuntimeError("CUDA error: device-side assert triggered")


def NoComplete():
    return object()
