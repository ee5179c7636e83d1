"""Exceptions raised by geosparse.

Every error the library raises on bad input derives from :class:`GeosparseError`, so
callers (and the command line) can catch one type and print its message.  Each message
says what is wrong and how to fix it.

A fix that names a library parameter (``pass allow_fewer=True``) is recorded as a
:class:`Remedy`, so that a front end which spells that parameter differently (the command
line: ``--allow-fewer``) can say the same thing in its own terms.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Remedy:
    """A fix named in an error message in library terms.

    ``text`` is the phrase of the message (``"pass allow_fewer=True"``), ``parameter`` the
    library parameter it is about (``"allow_fewer"``), ``template`` the same advice with
    ``{flag}`` standing for another interface's spelling of that parameter (``"pass {flag}"``).
    """

    text: str
    parameter: str
    template: str

    def respelled(self, message: str, flag: str) -> str:
        return message.replace(self.text, self.template.format(flag=flag))


class GeosparseError(Exception):
    """Base class of every error geosparse raises on bad input.

    ``remedies`` are the :class:`Remedy` phrases of the message (keyword only; none by default).
    """

    def __init__(self, *args: object, remedies: tuple[Remedy, ...] = ()) -> None:
        super().__init__(*args)
        self.remedies = tuple(remedies)


class InvalidDepthError(GeosparseError, ValueError):
    """Depth map with the wrong shape/dtype, non-finite or negative values, or no valid pixel."""


class ShapeMismatchError(GeosparseError, ValueError):
    """Arrays that must share a height and width (RGB, depth, labels, normals) do not."""


class InvalidImageError(GeosparseError, ValueError):
    """An RGB image with values that are not 0..255 (or [0, 1] floats): NaN/inf, negative, beyond
    255, a bool or masked array."""


class IntrinsicsError(GeosparseError, ValueError):
    """Camera intrinsics that are non-finite, non-positive, malformed or unknown."""


class DepthFileError(GeosparseError, OSError):
    """A file that is missing, unreadable, truncated or of an unsupported format."""


class NotEnoughPixelsError(GeosparseError, ValueError):
    """More samples were asked for than there are pixels that can be drawn."""


class UnknownNameError(GeosparseError, KeyError):
    """A sampler, backend, dataset or preset name that is not registered."""

    def __str__(self) -> str:  # KeyError quotes its message; show it plainly.
        return str(self.args[0]) if self.args else ""


class ConfigError(GeosparseError, ValueError):
    """An option string or configuration value that cannot be used."""


class ModelUnavailableError(ConfigError):
    """A model checkpoint, or the packages that run it, are not available on this machine."""


class CheckpointError(ModelUnavailableError):
    """A model checkpoint that is missing, unreadable, corrupt or made for another architecture."""


class OutputPathError(GeosparseError, OSError):
    """An output path that cannot be written, or that would overwrite an input or another output."""


class ExecutorError(GeosparseError, RuntimeError):
    """A distributed run that cannot start or go on: Ray missing or unreachable, workers that
    cannot start, a dataset that a worker cannot open."""


class WorkerLostError(GeosparseError, RuntimeError):
    """Every worker that held a frame died (killed, out of memory, node lost) up to the retry
    limit; the frame's remaining units are recorded as failed with this error."""


class PluginError(ConfigError):
    """Code from outside geosparse (a ``py:`` spec, an installed entry point) that cannot be
    used: its module cannot be imported, it has no such name, its options are not declared in
    a form geosparse reads, or its factory raised."""


class BackendError(GeosparseError, RuntimeError):
    """A completion backend that failed on a frame: it raised an error of its own (kept as the
    ``__cause__``), returned output that breaks the contract, or took too long."""


class BackendOutputError(BackendError, ValueError):
    """A completion backend returned something other than (H, W) float32 metres of the input's
    size: another type, shape or dtype, NaN/inf, negative depths, values in another unit, or
    depths far outside what its sparse input allows. The message names the backend: the fault
    is the model's, not the input's."""


class BackendTimeoutError(BackendError, TimeoutError):
    """A completion backend took longer than the run's time limit on one unit."""


class InputProblems(ConfigError):
    """Several problems with one call's inputs, found together before any work: ``errors``
    holds each (a :class:`GeosparseError`); the message is theirs, one per line."""

    def __init__(self, errors):
        self.errors = list(errors)
        super().__init__("\n".join(str(e) for e in self.errors))
