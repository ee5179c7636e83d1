"""Depth-completion backends: RGB + sparse depth → dense depth.

A backend is an object with ``complete(rgb, sparse, intrinsics) -> dense`` where ``rgb`` is
(H, W, 3) uint8, ``sparse`` (H, W) float32 metres with 0 = missing, ``intrinsics`` an
:class:`~geosparse.Intrinsics` (or None), and ``dense`` (H, W) float32 metres. Backends are
registered by name with :func:`register_backend` and built from a spec string
``"name:key=value,..."`` with :func:`get_backend`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import ConfigError, InvalidDepthError, UnknownNameError
from ..options import parse_spec
from ..validation import as_depth, as_rgb

__all__ = [
    "CompletionBackend",
    "register_backend",
    "get_backend",
    "available_backends",
    "complete",
    "check_inputs",
]


@runtime_checkable
class CompletionBackend(Protocol):
    """What every completion backend provides."""

    name: str

    def complete(self, rgb: np.ndarray, sparse: np.ndarray, intrinsics=None) -> np.ndarray:
        """(H, W, 3) uint8 + (H, W) float32 sparse metres → (H, W) float32 dense metres."""
        ...


_BACKENDS: dict[str, Callable[..., CompletionBackend]] = {}


def register_backend(name: str):
    """Decorator registering a backend factory (a class or function taking options)."""

    def decorate(factory):
        _BACKENDS[name] = factory
        return factory

    return decorate


def available_backends() -> list[str]:
    _load_builtin_backends()
    return sorted(_BACKENDS)


def get_backend(spec) -> CompletionBackend:
    """Build a backend from ``"name:key=value,..."`` (or return a backend object as is)."""
    if isinstance(spec, CompletionBackend):
        return spec
    _load_builtin_backends()
    name, options = parse_spec(str(spec))
    if name not in _BACKENDS:
        raise UnknownNameError(
            f"unknown completion backend {name!r}; choose one of {', '.join(sorted(_BACKENDS))}"
        )
    try:
        return _BACKENDS[name](**options)
    except TypeError as exc:
        raise ConfigError(f"backend {name!r} does not take these options {options}: {exc}") from None


def complete(rgb, sparse, intrinsics=None, *, backend="nearest") -> np.ndarray:
    """Complete ``sparse`` depth guided by ``rgb`` with the named backend."""
    rgb, sparse = check_inputs(rgb, sparse)
    return get_backend(backend).complete(rgb, sparse, intrinsics)


def check_inputs(rgb, sparse) -> tuple[np.ndarray, np.ndarray]:
    """Validate a backend's inputs: uint8 RGB and float32 sparse metres of one size."""
    sparse = as_depth(sparse, name="sparse depth")
    rgb = as_rgb(rgb, sparse)
    if not (sparse > 0).any():
        raise InvalidDepthError("sparse depth has no point to complete from; sample at least one pixel")
    return rgb, sparse


def _load_builtin_backends() -> None:
    # Imported lazily so that `import geosparse` stays light; each module registers itself.
    # `marigold` and `learned` import torch (and diffusers) only when their backend is built, so
    # listing backends works without them and a missing package is reported by that backend alone.
    from . import colorization, interpolation, learned, marigold  # noqa: F401
