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

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from ..errors import BackendError, BackendOutputError, GeosparseError, InvalidDepthError, PluginError
from ..intrinsics import Intrinsics
from ..registry import Registry
from ..validation import as_depth, as_rgb

#: A registered factory (a class or a function), returned as it is by the decorator.
F = TypeVar("F", bound=Callable)

__all__ = [
    "BACKENDS",
    "CompletionBackend",
    "Completion",
    "complete_with_uncertainty",
    "check_completion",
    "PLAUSIBLE_FACTOR",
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

    def complete(
        self, rgb: np.ndarray, sparse: np.ndarray, intrinsics: Intrinsics | None = None
    ) -> np.ndarray:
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


def complete_with_uncertainty(
    backend: CompletionBackend, rgb: np.ndarray, sparse: np.ndarray, intrinsics: Intrinsics | None = None
) -> Completion:
    """``backend``'s :class:`Completion` of one frame: its own ``complete_with_uncertainty``
    where it has one, otherwise its ``complete`` with no uncertainty; checked by
    :func:`check_completion` (every backend's output, built-in or not, goes through it).

    Raises :class:`~geosparse.errors.BackendOutputError` for output that breaks the contract
    and :class:`~geosparse.errors.BackendError` (the backend's own error as its cause) for a
    backend that raised anything but a :class:`~geosparse.errors.GeosparseError`.
    """
    name = getattr(backend, "name", type(backend).__name__)
    try:
        if hasattr(backend, "complete_with_uncertainty"):
            result = backend.complete_with_uncertainty(rgb, sparse, intrinsics)
        else:
            result = backend.complete(rgb, sparse, intrinsics)
    except GeosparseError:
        raise
    except Exception as exc:
        text = " ".join(str(exc).split())
        raise BackendError(
            f"backend {name!r} raised {type(exc).__name__}" + (f": {text}" if text else "")
        ) from exc
    completion = result if isinstance(result, Completion) else Completion(result)
    return check_completion(completion, np.asarray(sparse), name)


#: The dense depth at the sparse points, over the sparse depth there (median), outside which a
#: backend is taken to answer in another unit than metres (millimetres: 1000, centimetres: 100).
UNIT_RATIO_BOUNDS = (0.2, 5.0)
#: How far (as a factor) a completed depth may lie beyond the nearest and the farthest sparse
#: value: interpolating backends stay inside the sparse range, ``learned`` within 1.5x of it;
#: ten times the farthest point is no scene's depth but a broken model's.
PLAUSIBLE_FACTOR = 10.0


def check_completion(completion: Completion, sparse: np.ndarray, backend: str) -> Completion:
    """``completion`` if it keeps the backend contract for the (H, W) ``sparse`` metres it
    completed, else :class:`~geosparse.errors.BackendOutputError` saying what is wrong.

    The contract: ``depth`` a NumPy (H, W) float32 array of finite metres >= 0 (0 = left
    missing) whose median ratio to the sparse depth at the sparse points lies within
    :data:`UNIT_RATIO_BOUNDS` (so millimetres or centimetres are caught), every positive depth
    within :data:`PLAUSIBLE_FACTOR` of the sparse values' range, and not every pixel left
    missing; the half-widths, when given, arrays of the same shape, float32, finite and >= 0.
    """
    shape = sparse.shape
    _check_map(completion.depth, shape, backend, "dense depth")
    for label, half_width in (("68 %", completion.half_width_68), ("95 %", completion.half_width_95)):
        if half_width is not None:
            _check_map(half_width, shape, backend, f"{label} interval half-width")
    points = (sparse > 0) & (completion.depth > 0)
    if points.any():
        ratio = float(np.median(completion.depth[points] / sparse[points]))
        low, high = UNIT_RATIO_BOUNDS
        if not low <= ratio <= high:
            raise BackendOutputError(
                f"backend {backend!r} returned depth {ratio:.3g} times the sparse depth at the sparse "
                "points (median); it must return metres, as it is given (millimetres would be 1000 times)"
            )
    _check_plausible(completion.depth, sparse, backend)
    return completion


def _check_plausible(depth: np.ndarray, sparse: np.ndarray, backend: str) -> None:
    """Refuse a completion that fills nothing, or places depth far beyond its sparse values."""
    values = sparse[sparse > 0]
    filled = depth > 0
    if values.size == 0:
        return
    if not filled.any():
        raise BackendOutputError(
            f"backend {backend!r} returned no depth at all (every pixel 0 = missing) from "
            f"{values.size} sparse points; its output is unusable"
        )
    low, high = float(values.min()) / PLAUSIBLE_FACTOR, float(values.max()) * PLAUSIBLE_FACTOR
    outside = filled & ((depth < low) | (depth > high))
    if outside.any():
        shown = depth[filled]
        raise BackendOutputError(
            f"backend {backend!r} returned depth from {float(shown.min()):.4g} to "
            f"{float(shown.max()):.4g} m, "
            f"{int(outside.sum())} pixels outside [{low:.4g}, {high:.4g}] m ({PLAUSIBLE_FACTOR:g}x beyond "
            f"its sparse values of {float(values.min()):.4g} to {float(values.max()):.4g} m); its output "
            "is unusable (a broken model or checkpoint?)"
        )


def _check_map(values, shape: tuple, backend: str, what: str) -> None:
    if not isinstance(values, np.ndarray):
        raise BackendOutputError(
            f"backend {backend!r} returned its {what} as a {type(values).__name__}; return a NumPy "
            "float32 array (a torch tensor: tensor.detach().cpu().numpy())"
        )
    if values.shape != shape:
        raise BackendOutputError(
            f"backend {backend!r} returned {what} of shape {values.shape} for input of shape {shape}; "
            "return (H, W), the size of the sparse depth"
        )
    if values.dtype != np.float32:
        raise BackendOutputError(
            f"backend {backend!r} returned {what} of dtype {values.dtype}; return float32 metres "
            "(values.astype(np.float32))"
        )
    bad = ~np.isfinite(values)
    if bad.any():
        raise BackendOutputError(
            f"backend {backend!r} returned {what} with {int(bad.sum())} NaN/inf pixels of {values.size}; "
            "return finite values (0 where it has none)"
        )
    if (values < 0).any():
        raise BackendOutputError(
            f"backend {backend!r} returned {what} with {int((values < 0).sum())} negative pixels; "
            "depths are metres >= 0 (0 = missing)"
        )


#: The completion backends: built-in ones, installed packages' ``geosparse.backends`` entry
#: points, and ``py:module:factory`` (:class:`~geosparse.registry.Registry`).
BACKENDS = Registry("backend", title="completion backend", group="geosparse.backends")


def register_backend(name: str) -> Callable[[F], F]:
    """Decorator registering a backend factory: a class or function whose annotated keyword
    parameters are the backend's options."""
    return BACKENDS.register(name)


def available_backends() -> list[str]:
    """Names of the registered backends, with the installed plugins' (none imported).

    Examples
    --------
    >>> from geosparse.completion import available_backends
    >>> {"nearest", "linear", "colorization"} <= set(available_backends())
    True
    """
    return BACKENDS.names()


def check_backend_spec(spec: str) -> tuple[str, dict]:
    """``(name, options)`` of ``"name:key=value,..."`` with the options checked against the
    backend's declaration; nothing is built (no weights load; a ``py:`` backend's module is
    imported to read its declaration). Raises :class:`~geosparse.errors.UnknownNameError` for
    an unknown backend, :class:`~geosparse.errors.PluginError` for one from outside that
    cannot be loaded, and :class:`~geosparse.errors.ConfigError` for an unknown option or a
    value that does not fit."""
    return BACKENDS.check(spec)


def get_backend(spec: str | CompletionBackend) -> CompletionBackend:
    """Build a backend from ``"name:key=value,..."`` (or return a backend object as is).

    A backend from outside geosparse whose factory raises, or returns something without a
    ``complete`` method, raises :class:`~geosparse.errors.PluginError`."""
    if isinstance(spec, CompletionBackend):
        return spec
    name, options = BACKENDS.check(spec)
    member = BACKENDS.member(name)
    backend = member(**options)
    if not callable(getattr(backend, "complete", None)):
        raise PluginError(
            f"{member.what} ({member.origin}) built a {type(backend).__name__}, which has no "
            "complete(rgb, sparse, intrinsics) method"
        )
    if not isinstance(getattr(backend, "name", None), str):
        with contextlib.suppress(AttributeError):  # a backend without a name is called by its spec
            backend.name = name
    return backend


def complete(
    rgb: ArrayLike,
    sparse: ArrayLike,
    intrinsics: Intrinsics | None = None,
    *,
    backend: str | CompletionBackend = "nearest",
) -> np.ndarray:
    """Complete ``sparse`` depth guided by ``rgb`` with the named backend.

    Examples
    --------
    >>> import numpy as np
    >>> from geosparse.completion import complete
    >>> rgb = np.zeros((4, 5, 3), np.uint8)
    >>> sparse = np.zeros((4, 5), np.float32)
    >>> sparse[0, 0], sparse[3, 4] = 1.0, 3.0  # two measured pixels
    >>> complete(rgb, sparse, backend="nearest")  # each pixel takes its nearest measurement
    array([[1., 1., 1., 1., 3.],
           [1., 1., 1., 3., 3.],
           [1., 1., 3., 3., 3.],
           [1., 3., 3., 3., 3.]], dtype=float32)
    """
    rgb, sparse = check_inputs(rgb, sparse)
    return complete_with_uncertainty(get_backend(backend), rgb, sparse, intrinsics).depth


def check_inputs(rgb: ArrayLike, sparse: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Validate a backend's inputs: uint8 RGB and float32 sparse metres of one size."""
    sparse = as_depth(sparse, name="sparse depth")
    rgb = as_rgb(rgb, sparse)
    if not (sparse > 0).any():
        raise InvalidDepthError("sparse depth has no point to complete from; sample at least one pixel")
    return rgb, sparse
