"""Deprecated alias of :mod:`geosparse.geometry.backprojection` (the module moved there): its
public names, re-exported with a :class:`DeprecationWarning` on import."""

import warnings

from .geometry.backprojection import *  # noqa: F403
from .geometry.backprojection import __all__  # noqa: F401

warnings.warn(
    "geosparse.backprojection moved to geosparse.geometry.backprojection: import from geosparse.geometry",
    DeprecationWarning,
    stacklevel=2,
)
