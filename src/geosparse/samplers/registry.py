"""The sampler registry: what a sampler receives, how it is registered, and :func:`sample`.

A sampler is a function ``fn(request, rng, **options) -> (flat_indices, weights)`` registered
by name with :func:`register_sampler`. Its options are its annotated keyword parameters
(:mod:`geosparse.options`): :func:`sample` checks the options of a call against them, validates
the input, calls the sampler and builds the :class:`SparseSample`. ``flat_indices`` index the
flattened (H·W) image, in the order they were drawn; ``weights`` is the per-pixel (H, W) score
used, None, or a function without arguments that computes it (for a sampler that scored only
the pixels it proposed: the map is computed when the sample's ``weights`` is read). The depth
values at the drawn pixels come from the dense map, or, for a sampler registered with
``values_from="given"``, from the frame's own sparse points (``given=``).

This module knows no sampler; the built-in ones register themselves in the modules of
:mod:`geosparse.samplers`, which imports them all.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import ArrayLike

from ..defaults import DEFAULT_SAMPLER
from ..errors import ConfigError, GeosparseError, NotEnoughPixelsError, Remedy
from ..geometry import DEFAULT_NORMALS, NormalOptions, SurfaceNormals, estimate_normals
from ..intrinsics import Intrinsics, IntrinsicsLike
from ..limits import check_count
from ..options import format_spec, parse_spec
from ..registry import Registry
from ..validation import as_depth, as_rgb, check_intrinsics, check_same_size, check_seed

#: What seeds a draw: an integer, a :class:`numpy.random.SeedSequence`, or None (fresh OS entropy).
SeedLike = int | np.random.SeedSequence | None

__all__ = [
    "SeedLike",
    "SAMPLERS",
    "SparseSample",
    "SampleRequest",
    "sample",
    "register_sampler",
    "available_samplers",
    "check_sampler_spec",
    "resolved_sampler_spec",
    "make_rng",
]


@dataclass(frozen=True)
class SparseSample:
    """The sparse depth drawn from a dense map.

    Attributes
    ----------
    depth : (H, W) float32 metres: the input depth at the K drawn pixels, 0 elsewhere.
    rows, cols : (K,) int64 pixel coordinates in draw order.
    weights : (H, W) float32 per-pixel scores the sampler used, or None (uniform); a sampler
        that scored only the pixels it proposed leaves a function here, and the property
        computes the map when it is first read.
    sampler : the sampler's name.
    """

    depth: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    _weights: np.ndarray | Callable[[], np.ndarray] | None = field(repr=False)
    sampler: str

    @property
    def weights(self) -> np.ndarray | None:
        """(H, W) float32 per-pixel scores the sampler used, or None (uniform)."""
        if callable(self._weights):
            object.__setattr__(self, "_weights", self._weights())  # computed once, when asked for
        return self._weights

    @property
    def k(self) -> int:
        return int(self.rows.size)

    @property
    def mask(self) -> np.ndarray:
        """(H, W) bool, True at the drawn pixels."""
        mask = np.zeros(self.depth.shape, dtype=bool)
        mask[self.rows, self.cols] = True
        return mask

    @property
    def values(self) -> np.ndarray:
        """(K,) float32 depths at the drawn pixels, in draw order."""
        return self.depth[self.rows, self.cols]


@dataclass
class SampleRequest:
    """Everything a sampler may look at. Arrays are validated and share one (H, W).

    ``given`` is the frame's own sparse depth, (H, W) float32 metres with 0 where there is no
    point (a dataset's precomputed hints, LiDAR or visual-inertial points), or None.
    """

    depth: np.ndarray
    k: int
    allow_fewer: bool = False
    intrinsics: Intrinsics | None = None
    rgb: np.ndarray | None = None
    labels: np.ndarray | None = None
    normals: SurfaceNormals | None = None
    given: np.ndarray | None = None
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def valid(self) -> np.ndarray:
        return self.depth > 0

    def surface_normals(self, options: NormalOptions = DEFAULT_NORMALS) -> SurfaceNormals:
        """Normals of the request's depth with the neighbourhood ``options`` (the precomputed
        ones when they were estimated with the same options)."""
        if self.normals is not None and self.normals.options == options:
            return self.normals
        if options not in self._cache:
            if self.intrinsics is None:
                given = (
                    ""
                    if self.normals is None
                    else (f"; the normals given were estimated with {self.normals.options}, not {options}")
                )
                raise ConfigError(f"this sampler needs camera intrinsics (intrinsics=...){given}")
            self._cache[options] = estimate_normals(
                self.depth,
                self.intrinsics,
                window=options.window,
                radius=options.radius,
                min_points=options.min_points,
            )
        return self._cache[options]

    def checked_k(self, available: int, what: str = "valid pixels") -> int:
        """K, or all ``available`` with ``allow_fewer``; raises if K cannot be met."""
        if self.k <= available:
            return self.k
        if self.allow_fewer:
            return available
        raise NotEnoughPixelsError(
            f"asked for k={self.k} samples but only {available} {what} can be drawn; "
            "lower k, or pass allow_fewer=True to take all of them",
            remedies=(Remedy("pass allow_fewer=True", "allow_fewer", "pass {flag}"),),
        )


SamplerFn = Callable[..., tuple[np.ndarray, np.ndarray | None]]
ValueSource = Literal["depth", "given"]
_VALUE_SOURCES = get_args(ValueSource)


#: The samplers: built-in ones, installed packages' ``geosparse.samplers`` entry points, and
#: ``py:module:function`` (:class:`~geosparse.registry.Registry`). A sampler from outside that
#: takes its values from the frame's own points sets ``fn.values_from = "given"``.
SAMPLERS = Registry("sampler", group="geosparse.samplers", skip=2, meta={"values_from": "depth"})


def register_sampler(
    name: str, *, values_from: Literal["depth", "given"] = "depth"
) -> Callable[[SamplerFn], SamplerFn]:
    """Decorator that registers ``fn(request, rng, **options)`` under ``name``.

    The options are the parameters after ``request`` and ``rng``, checked on every call
    against their annotations (:class:`~geosparse.options.OptionSpec`). ``values_from``
    says where the depth of the drawn pixels comes from: the dense map (``"depth"``), or
    ``request.given`` for a sampler that picks among the frame's own sparse points.
    """
    if values_from not in _VALUE_SOURCES:
        raise ValueError(f"values_from must be 'depth' or 'given', got {values_from!r}")
    return SAMPLERS.register(name, values_from=values_from)


def available_samplers() -> list[str]:
    """Names of the registered samplers, with the installed plugins' (none imported).

    Examples
    --------
    >>> from geosparse import available_samplers
    >>> {"uniform", "geometry", "poisson-disk", "stratified"} <= set(available_samplers())
    True
    """
    return SAMPLERS.names()


def check_sampler_spec(spec: str) -> tuple[str, dict]:
    """``(name, options)`` of ``"name:key=value,..."`` with the options checked against the
    sampler's declaration, without drawing anything: what :func:`sample` would refuse of the
    spec before it looks at a frame. Raises :class:`~geosparse.errors.UnknownNameError` for an
    unknown sampler and :class:`~geosparse.errors.ConfigError` for an unknown option or a value
    that does not fit."""
    return SAMPLERS.check(spec)


def resolved_sampler_spec(spec: str) -> str:
    """``spec`` without the options it sets to their defaults (``geometry:beta=1`` is
    ``geometry``), the others sorted: what a resumed run compares. A spec that cannot be
    checked (an unknown name) comes back in its plain sorted form."""
    try:
        return SAMPLERS.canonical(spec)
    except GeosparseError:
        name, options = parse_spec(str(spec))
        return format_spec(name, options)


def make_rng(seed: SeedLike = None, rng: np.random.Generator | None = None) -> np.random.Generator:
    """The generator to use: ``rng`` if given, else one seeded with ``seed``."""
    if rng is not None and seed is not None:
        raise ConfigError("give either seed or rng, not both")
    if rng is not None:
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        return rng
    return np.random.default_rng(check_seed(seed))


def sample(
    depth: ArrayLike,
    k: int,
    *,
    sampler: str = DEFAULT_SAMPLER,
    intrinsics: IntrinsicsLike | None = None,
    seed: SeedLike = None,
    rng: np.random.Generator | None = None,
    rgb: ArrayLike | None = None,
    labels: ArrayLike | None = None,
    normals: SurfaceNormals | None = None,
    given: ArrayLike | None = None,
    allow_fewer: bool = False,
    allow_nonfinite: bool = False,
    **options: Any,
) -> SparseSample:
    """Draw K distinct pixels of ``depth`` with the named sampler.

    Parameters
    ----------
    depth : (H, W) float metres, 0 = missing. NaN/inf raise unless ``allow_nonfinite``.
    k : number of pixels to draw (> 0).
    sampler : registered name, optionally with options (``"geometry:beta=4"``); keyword
        ``options`` are merged over those of the string. Default
        :data:`~geosparse.defaults.DEFAULT_SAMPLER` (``"poisson-disk:weight=geometry"``,
        the best in the sampler study); ``"geometry"`` is the paper's sampler.
    intrinsics : needed by geometric samplers.
    seed, rng : the source of randomness (one of them; neither = fresh OS entropy).
    rgb : (H, W, 3) uint8 image, for samplers that look at the image.
    labels : (H, W) int semantic labels, for samplers that use them.
    normals : precomputed :class:`SurfaceNormals` of ``depth``, to share work between several
        draws; used when the sampler asks for the neighbourhood they were estimated with.
    given : (H, W) float metres, 0 = no point: the frame's own sparse points (a dataset's
        ``frame.extra["sparse"]``), for the ``given`` sampler, whose output takes its depth
        values from this map; other samplers ignore it. NaN/inf as for ``depth``.
    allow_fewer : if fewer than K pixels can be drawn, return them all instead of raising
        :class:`~geosparse.errors.NotEnoughPixelsError`.

    Returns
    -------
    :class:`SparseSample`.

    Examples
    --------
    >>> import numpy as np
    >>> from geosparse import Intrinsics
    >>> depth = np.full((4, 5), 2.0, np.float32)  # a wall 2 m in front of the camera
    >>> intr = Intrinsics(fx=2.0, fy=2.0, cx=2.0, cy=1.5)
    >>> from geosparse import sample
    >>> drawn = sample(depth, 3, sampler="uniform", seed=0)
    >>> drawn.rows.size, float(drawn.depth.sum()), drawn.sampler  # 3 pixels of 2 m
    (3, 6.0, 'uniform')
    >>> again = sample(depth, 3, sampler="uniform", seed=0)
    >>> bool((again.rows == drawn.rows).all() and (again.cols == drawn.cols).all())  # same seed
    True
    >>> weighted = sample(depth, 3, sampler="geometry", intrinsics=intr, seed=0)  # the paper's sampler
    >>> weighted.sampler, weighted.weights.shape
    ('geometry', (4, 5))
    """
    name, options = SAMPLERS.check(sampler, **options)
    member = SAMPLERS.member(name)
    request = _build_request(depth, k, intrinsics, rgb, labels, normals, given, allow_fewer, allow_nonfinite)
    flat, weights = member(request, make_rng(seed, rng), **options)
    flat = np.asarray(flat, dtype=np.int64)
    if member.external:
        _check_draws(flat, request, member.what)
    rows, cols = np.divmod(flat, request.depth.shape[1])
    values_from = member.meta["values_from"]
    if values_from not in _VALUE_SOURCES:
        raise ConfigError(f"{member.what} sets values_from={values_from!r}; it must be 'depth' or 'given'")
    if values_from == "given" and request.given is None:
        raise ConfigError(f"{member.what} takes its values from the frame's own points; pass given=...")
    source = request.given if values_from == "given" else request.depth
    sparse = np.zeros_like(request.depth)
    sparse[rows, cols] = source[rows, cols]
    return SparseSample(sparse, rows, cols, weights, name)


def _check_draws(flat: np.ndarray, request: SampleRequest, what: str) -> None:
    """A sampler from outside must return distinct in-image flat indices, at most K of them."""
    size = request.depth.size
    if flat.ndim != 1 or flat.size > request.k or (flat.size and (flat.min() < 0 or flat.max() >= size)):
        raise ConfigError(
            f"{what} returned {flat.size} indices of shape {flat.shape} for k={request.k} (range "
            f"{flat.min(initial=0)}..{flat.max(initial=0)}); return at most K flat indices in [0, H*W)"
        )
    if np.unique(flat).size != flat.size:
        raise ConfigError(f"{what} returned the same pixel twice; return distinct flat indices")


def _build_request(
    depth, k, intrinsics, rgb, labels, normals, given, allow_fewer, allow_nonfinite
) -> SampleRequest:
    depth = as_depth(depth, allow_nonfinite=allow_nonfinite)
    k = check_count(k, "k")
    intr = None if intrinsics is None else check_intrinsics(intrinsics, depth)
    rgb = None if rgb is None else as_rgb(rgb, depth)
    if labels is not None:
        labels = np.asarray(labels)
        check_same_size(depth, labels, "labels")
    if normals is not None:
        check_same_size(depth, normals.valid, "normals")
    if given is not None:
        given = as_depth(given, allow_nonfinite=allow_nonfinite, name="the given sparse depth")
        check_same_size(depth, given, "the given sparse depth")
    return SampleRequest(depth, k, allow_fewer, intr, rgb, labels, normals, given)
