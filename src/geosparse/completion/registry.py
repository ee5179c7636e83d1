"""The completion-backend registry: what a backend is, how it is registered and built.

A backend is an object with ``complete(rgb, sparse, intrinsics) -> dense`` where ``rgb`` is
(H, W, 3) uint8, ``sparse`` (H, W) float32 metres with 0 = missing, ``intrinsics`` an
:class:`~geosparse.Intrinsics` (or None), and ``dense`` (H, W) float32 metres. Backends are
registered by name with :func:`register_backend` and built from a spec string
``"name:key=value,..."`` with :func:`get_backend`; the options of a spec are checked against
the annotated parameters of the factory (:class:`~geosparse.options.OptionSpec`), by
:func:`check_backend_spec` without building anything.

This module knows no backend; the built-in ones register themselves in the modules of
:mod:`geosparse.completion`, which imports them all.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import InvalidDepthError, UnknownNameError
from ..options import OptionSpec, parse_spec
from ..validation import as_depth, as_rgb

__all__ = [
    "CompletionBackend",
    "Completion",
    "complete_with_uncertainty",
    "register_backend",
    "get_backend",
    "available_backends",
    "complete",
    "check_inputs",
    "check_backend_spec",
]


@runtime_checkable
class CompletionBackend(Protocol):
    """What every completion backend provides."""

    name: str

    def complete(self, rgb: np.ndarray, sparse: np.ndarray, intrinsics=None) -> np.ndarray:
        """(H, W, 3) uint8 + (H, W) float32 sparse metres → (H, W) float32 dense metres."""
        ...


@dataclass(frozen=True)
class Completion:
    """A completion with what the backend knows about its own errors.

    depth : (H, W) float32 metres.
    half_width_68, half_width_95 : (H, W) float32 metres or None: the half-widths of the
        backend's central 68 % and 95 % predictive intervals around ``depth`` (None for a
        backend that gives no uncertainty).
    bounded : pixels whose prediction the backend's output bound changed (0 = none, or a
        backend without a bound).
    """

    depth: np.ndarray
    half_width_68: np.ndarray | None = None
    half_width_95: np.ndarray | None = None
    bounded: int = 0

    @property
    def has_uncertainty(self) -> bool:
        return self.half_width_68 is not None


def complete_with_uncertainty(backend: CompletionBackend, rgb, sparse, intrinsics=None) -> Completion:
    """``backend``'s :class:`Completion` of one frame: its own ``complete_with_uncertainty``
    where it has one, otherwise its ``complete`` with no uncertainty."""
    if hasattr(backend, "complete_with_uncertainty"):
        return backend.complete_with_uncertainty(rgb, sparse, intrinsics)
    return Completion(backend.complete(rgb, sparse, intrinsics))


_BACKENDS: dict[str, tuple[Callable[..., CompletionBackend], OptionSpec]] = {}


def register_backend(name: str):
    """Decorator registering a backend factory: a class or function whose annotated keyword
    parameters are the backend's options."""

    def decorate(factory):
        _BACKENDS[name] = factory, OptionSpec.of(factory, f"backend {name!r}")
        return factory

    return decorate


def available_backends() -> list[str]:
    """Names of the registered backends."""
    return sorted(_BACKENDS)


def check_backend_spec(spec: str) -> tuple[str, dict]:
    """``(name, options)`` of ``"name:key=value,..."`` with the options checked against the
    backend's declaration; nothing is built (no weights load). Raises
    :class:`~geosparse.errors.UnknownNameError` for an unknown backend and
    :class:`~geosparse.errors.ConfigError` for an unknown option or a value that does not fit."""
    name, options = parse_spec(str(spec))
    if name not in _BACKENDS:
        raise UnknownNameError(
            f"unknown completion backend {name!r}; choose one of {', '.join(available_backends())}"
        )
    return name, _BACKENDS[name][1].check(options)


def get_backend(spec) -> CompletionBackend:
    """Build a backend from ``"name:key=value,..."`` (or return a backend object as is)."""
    if isinstance(spec, CompletionBackend):
        return spec
    name, options = check_backend_spec(spec)
    return _BACKENDS[name][0](**options)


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
