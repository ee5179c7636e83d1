"""Exceptions raised by geosparse.

Every error the library raises on bad input derives from :class:`GeosparseError`, so
callers (and the command line) can catch one type and print its message.  Each message
says what is wrong and how to fix it.
"""


class GeosparseError(Exception):
    """Base class of every error geosparse raises on bad input."""


class InvalidDepthError(GeosparseError, ValueError):
    """Depth map with the wrong shape/dtype, non-finite or negative values, or no valid pixel."""


class ShapeMismatchError(GeosparseError, ValueError):
    """Arrays that must share a height and width (RGB, depth, labels, normals) do not."""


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
