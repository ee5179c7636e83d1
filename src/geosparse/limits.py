"""The largest counts and durations geosparse takes, and the one check every option and
argument of that kind goes through.

A count (sparse points K, frames, scenes, steps, batch, workers, figures, ...) is an integer
between its least value and :data:`MAX_COUNT`; a seed an integer from 0 to :data:`MAX_SEED`;
a training time a finite number of minutes above 0 and at most :data:`MAX_MINUTES`. Anything
else is a :class:`~geosparse.errors.ConfigError` that states the limits: never clamped, never
passed on to fail later as an ``OverflowError`` or a loop without end. The command line states
the same limits in ``--help`` (:func:`count_range`).
"""

from __future__ import annotations

from .errors import ConfigError
from .options import Range, check_number

__all__ = [
    "MAX_COUNT",
    "MAX_SEED",
    "MAX_MINUTES",
    "MAX_PROCESSES",
    "MAX_SECONDS",
    "check_seconds",
    "MAX_RENDER_SIDE",
    "MAX_GENERATED_FRAMES",
    "check_count",
    "check_counts",
    "check_seed_value",
    "check_minutes",
    "count_range",
]

#: The largest count: 10^9 sparse points, frames, steps, ... (a 4K frame has 8.3·10^6 pixels).
MAX_COUNT = 10**9
#: The largest seed: what a signed 64-bit integer holds (JSON readers, NumPy arrays).
MAX_SEED = 2**63 - 1
#: The longest training: one year of minutes.
MAX_MINUTES = 366 * 24 * 60
#: The longest time limit in seconds (a unit's, a worker's start): one year. Beyond it the
#: system's timers overflow.
MAX_SECONDS = 366 * 24 * 3600.0
#: The most worker processes or threads one command starts on one machine.
MAX_PROCESSES = 4096
#: The largest side (pixels) of a frame geosparse renders (synthetic scenes, training frames
#: with their scales).
MAX_RENDER_SIDE = 16384
#: The most frames of a generated (synthetic) dataset: their ids are listed up front.
MAX_GENERATED_FRAMES = 10**6


def count_range(low: int = 1, high: int = MAX_COUNT) -> str:
    """The limits of a count in words: ``"an integer from 1 to 1000000000"``."""
    return f"an integer from {low} to {high}"


def check_count(value, name: str, low: int = 1, high: int = MAX_COUNT) -> int:
    """``value`` as a Python int if it is an integer in [low, high]; else :class:`ConfigError`
    ``"NAME must be an integer from LOW to HIGH, got VALUE"``."""
    try:
        return check_number(value, name, Range(low, high), integer=True)
    except ConfigError:
        raise ConfigError(f"{name} must be {count_range(low, high)}, got {_shown(value)}") from None


def check_counts(values, name: str, low: int = 1, high: int = MAX_COUNT) -> tuple[int, ...]:
    """Every value of ``values`` through :func:`check_count` (the message names the list)."""
    return tuple(check_count(v, name, low, high) for v in values)


def check_seed_value(value, name: str = "seed") -> int:
    """A seed: an integer from 0 to :data:`MAX_SEED`."""
    return check_count(value, name, 0, MAX_SEED)


def check_minutes(value, name: str = "minutes") -> float:
    """A training time: a finite number of minutes in (0, :data:`MAX_MINUTES`]."""
    return _check_duration(value, name, MAX_MINUTES, f"minutes above 0 and at most {MAX_MINUTES}")


def check_seconds(value, name: str) -> float:
    """A time limit: a finite number of seconds in (0, :data:`MAX_SECONDS`]."""
    return _check_duration(value, name, MAX_SECONDS, f"seconds above 0 and at most {MAX_SECONDS:.0f}")


def _check_duration(value, name: str, maximum: float, bounds: str) -> float:
    """A finite duration in (0, maximum], with one message for every way it can be wrong."""
    try:
        return check_number(value, name, Range(0.0, maximum, open_low=True))
    except ConfigError:
        raise ConfigError(
            f"{name} must be a finite number of {bounds} (a year), got {_shown(value)}"
        ) from None


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:20] + "..." + text[-8:] + f" ({len(text)} characters)"
