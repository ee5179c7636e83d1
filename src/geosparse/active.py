"""The ``active`` sampler: K measurements chosen in rounds where a completion model is unsure.

``active:backend=learned,rounds=4,weight=geometry`` draws K pixels in R rounds (the quotas
⌈K/R⌉ or ⌊K/R⌋, the larger ones first):

1. the first round is a coverage draw: reliability-weighted Poisson-disk sampling
   (``poisson-disk:weight=geometry``'s law; ``weight=uniform``: plain Poisson-disk) of the first
   quota;
2. every next round completes the frame (RGB + the points so far) with the backend and scores
   each drawable pixel by the backend's uncertainty there times its reliability
   (``weight=geometry``: cos^β θ and the optional terms; ``weight=uniform``: 1 on every pixel
   with depth); the round's quota is then taken greedily in decreasing score (ties at random),
   a pixel only where it is at least ``spacing`` pixels from every point chosen so far. If the
   pixels that keep the spacing run out before the quota is met, the spacing is halved (below
   1 pixel: none) and the greedy pass goes on, so the sampler gives K whenever K pixels are
   drawable.

The uncertainty is the backend's own where it gives one: for ``learned`` the half-width of its
central 68 % predictive interval in metres (:class:`~geosparse.completion.Completion`). For a
backend without one, name an ensemble, ``backend=linear+nearest+learned``: the uncertainty is
then the spread (population standard deviation, metres) of the members' completions.

Cost: R − 1 completions per frame with one backend (R − 1 per member with an ensemble), on top
of the reliability map; the completion the frame is evaluated with is one more. The options
``checkpoint``/``device``/``threads`` go to every ``learned`` member. Backends are built once
per process and reused.

This module sits above both :mod:`geosparse.samplers` and :mod:`geosparse.completion` (the
``learned`` backend's package imports the samplers, so the samplers may not import the
backends); ``import geosparse`` imports it, which registers the sampler.
"""

from __future__ import annotations

import functools
import math
from typing import Annotated, Literal

import numba
import numpy as np

from .compat import Unpack
from .completion import CompletionBackend, check_backend_spec, complete_with_uncertainty, get_backend
from .errors import ConfigError
from .geometry import ReliabilityOptions
from .limits import MAX_PROCESSES
from .options import Range, format_spec
from .samplers import SampleRequest, register_sampler
from .samplers.paper import geometry_weights
from .samplers.spatial import poisson_disk_indices, poisson_disk_radius_bound

__all__ = ["round_quotas", "default_spacing", "spaced_greedy", "uncertainty_map", "ensemble_members"]

#: The default spacing is this fraction of the Poisson-disk radius bound for K points,
#: √(N/(πK)) − 1/√2 (:func:`~geosparse.samplers.spatial.poisson_disk_radius_bound`).
SPACING_FACTOR = 2.5


def round_quotas(k: int, rounds: int) -> list[int]:
    """The number of points of each of ``rounds`` rounds: ⌈k/R⌉ for the first k mod R rounds,
    ⌊k/R⌋ for the others (rounds that would get none are dropped)."""
    base, extra = divmod(int(k), int(rounds))
    return [q for q in (base + (i < extra) for i in range(int(rounds))) if q > 0]


def default_spacing(n_candidates: int, k: int) -> float:
    """The default minimum spacing (pixels) of the uncertainty rounds for K of N drawable pixels:
    :data:`SPACING_FACTOR` times the Poisson-disk radius bound."""
    return SPACING_FACTOR * poisson_disk_radius_bound(n_candidates, k)


def ensemble_members(
    backend: str, checkpoint: str | None = None, device: str | None = None, threads: int | None = None
) -> tuple[str, ...]:
    """The canonical backend specs of ``"name"`` or ``"a+b+c"``; the ``learned`` members get
    ``checkpoint``/``device``/``threads``. Raises :class:`~geosparse.errors.UnknownNameError` for an
    unknown backend, :class:`ConfigError` for a member named twice or an empty name."""
    names = [n.strip() for n in str(backend).split("+")]
    if any(not n for n in names):
        raise ConfigError(f"backend={backend!r} has an empty member; write e.g. backend=linear+nearest")
    if len(set(names)) != len(names):
        raise ConfigError(f"backend={backend!r} names a member twice; an ensemble needs distinct backends")
    learned = {"checkpoint": checkpoint, "device": device, "threads": threads}
    learned = {key: value for key, value in learned.items() if value is not None}
    specs = []
    for name in names:
        options = learned if name == "learned" else {}
        specs.append(format_spec(*check_backend_spec(format_spec(name, options))))
    if learned and "learned" not in names:
        raise ConfigError(
            f"checkpoint/device/threads apply to the learned backend, which backend={backend!r} does not use"
        )
    return tuple(specs)


@functools.lru_cache(maxsize=8)
def _built(spec: str) -> CompletionBackend:
    """The backend of ``spec``, built once per process (a learned model loads once)."""
    return get_backend(spec)


def uncertainty_map(
    backends: tuple[CompletionBackend, ...], rgb: np.ndarray, sparse: np.ndarray, intrinsics=None
) -> np.ndarray:
    """(H, W) float32 metres: the one backend's 68 % half-width, or the population standard
    deviation of several backends' completions of ``sparse`` (float32 metres, 0 = none) guided
    by ``rgb`` ((H, W, 3) uint8)."""
    if len(backends) == 1:
        result = complete_with_uncertainty(backends[0], rgb, sparse, intrinsics)
        if not result.has_uncertainty:
            name = getattr(backends[0], "name", type(backends[0]).__name__)
            raise ConfigError(
                f"backend {name!r} gives no uncertainty; name an ensemble whose disagreement "
                "is used instead, e.g. backend=linear+nearest+learned, or use backend=learned"
            )
        return np.asarray(result.half_width_68, dtype=np.float32)
    stack = np.stack([np.asarray(b.complete(rgb, sparse, intrinsics), np.float64) for b in backends])
    return stack.std(axis=0).astype(np.float32)


def disk_offsets(radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(M,) int64 row and column offsets of the pixels at distance < ``radius`` from a pixel
    (itself included); none for a radius below 1."""
    if radius < 1.0:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    reach = math.ceil(radius) - 1
    dy, dx = np.mgrid[-reach : reach + 1, -reach : reach + 1]
    inside = dy * dy + dx * dx < radius * radius
    return dy[inside].astype(np.int64), dx[inside].astype(np.int64)


@numba.njit(cache=True)
def _block(blocked, p, dy, dx, height, width):
    """Mark the disk of offsets (dy, dx) around flat pixel ``p`` in flat ``blocked``."""
    row, col = p // width, p % width
    for j in range(dy.size):
        r, c = row + dy[j], col + dx[j]
        if 0 <= r < height and 0 <= c < width:
            blocked[r * width + c] = True


@numba.njit(cache=True)
def _greedy_pass(order, free, blocked, dy, dx, height, width, taken, n_taken):
    """Take the pixels of ``order`` that are free and not blocked, blocking a disk around each,
    into ``taken`` from position ``n_taken`` until it is full; returns the new count."""
    for p in order:
        if n_taken == taken.size:
            break
        if free[p] and not blocked[p]:
            taken[n_taken] = p
            n_taken += 1
            free[p] = False
            _block(blocked, p, dy, dx, height, width)
    return n_taken


def spaced_greedy(
    score: np.ndarray,
    drawable: np.ndarray,
    chosen: np.ndarray,
    quota: int,
    spacing: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """``quota`` flat indices of ``drawable`` pixels not in ``chosen``, in decreasing ``score``
    (ties in random order), each at least ``spacing`` pixels from every point of ``chosen`` and
    every one taken before it; where those run out the spacing halves (below 1: no spacing).

    Parameters
    ----------
    score : (H, W) float scores. drawable : (H, W) bool, the pixels that may be taken.
    chosen : (M,) int64 flat indices already taken. quota : ≤ the drawable pixels not in chosen.
    spacing : minimum distance in pixels (0 = none).

    Returns
    -------
    (quota,) int64 flat indices in the order they were taken.
    """
    height, width = score.shape
    chosen = np.asarray(chosen, dtype=np.int64)
    free = drawable.ravel().copy()
    free[chosen] = False
    candidates = np.flatnonzero(free)
    if quota > candidates.size:
        raise ConfigError(f"cannot take {quota} of {candidates.size} free pixels")
    order = candidates[np.lexsort((rng.random(candidates.size), -score.ravel()[candidates]))]
    taken = np.empty(int(quota), dtype=np.int64)
    n_taken, radius = 0, float(spacing)
    while n_taken < quota:
        dy, dx = disk_offsets(radius)
        blocked = np.zeros(score.size, dtype=bool)
        for p in np.concatenate([chosen, taken[:n_taken]]):
            _block(blocked, p, dy, dx, height, width)
        n_taken = _greedy_pass(order, free, blocked, dy, dx, height, width, taken, n_taken)
        radius = radius / 2 if radius >= 1.0 else 0.0
    return taken


@register_sampler("active")
def _active(
    request: SampleRequest,
    rng: np.random.Generator,
    *,
    backend: str | CompletionBackend = "learned",
    rounds: Annotated[int, Range(1)] = 4,
    weight: Literal["uniform", "geometry"] = "geometry",
    spacing: Annotated[float, Range(0)] | None = None,
    checkpoint: str | None = None,
    device: Literal["cpu", "cuda"] | None = None,
    threads: Annotated[int, Range(1, MAX_PROCESSES)] | None = None,
    **geometry_options: Unpack[ReliabilityOptions],
):
    """K pixels in R rounds: a coverage draw, then where the backend is least sure × reliability."""
    if weight == "uniform" and geometry_options:
        raise ConfigError(
            f"options {sorted(geometry_options)} only apply with weight=geometry; "
            "add weight=geometry or drop them"
        )
    backends = _backends(backend, checkpoint, device, threads) if rounds > 1 else ()
    if rounds > 1 and request.rgb is None:
        raise ConfigError(
            "the active sampler completes the frame between its rounds: "
            "give the colour image (rgb=..., --rgb)"
        )
    reliability = geometry_weights(request, **geometry_options) if weight == "geometry" else None
    drawable = request.valid if reliability is None else reliability > 0
    n_drawable = int(np.count_nonzero(drawable))
    what = "valid pixels" if reliability is None else "pixels with a positive reliability"
    k = request.checked_k(n_drawable, what)
    quotas = round_quotas(k, rounds)
    first = request.valid.view(np.uint8) if reliability is None else np.ascontiguousarray(reliability)
    schedule = None if reliability is None else int(np.count_nonzero(request.valid))
    chosen, _ = poisson_disk_indices(first, quotas[0], rng, schedule_pixels=schedule)
    radius = default_spacing(n_drawable, k) if spacing is None else float(spacing)
    weights = np.ones(request.depth.shape, np.float32) if reliability is None else reliability
    for quota in quotas[1:]:
        sparse = np.zeros_like(request.depth)
        sparse.ravel()[chosen] = request.depth.ravel()[chosen]
        score = uncertainty_map(backends, request.rgb, sparse, request.intrinsics) * weights
        chosen = np.concatenate([chosen, spaced_greedy(score, drawable, chosen, quota, radius, rng)])
    return chosen, reliability


def _backends(backend, checkpoint, device, threads) -> tuple[CompletionBackend, ...]:
    if not isinstance(backend, str):
        if checkpoint is not None or device is not None or threads is not None:
            raise ConfigError(
                "checkpoint/device/threads apply to a backend named by string, not to an object"
            )
        return (backend,)
    return tuple(_built(spec) for spec in ensemble_members(backend, checkpoint, device, threads))
