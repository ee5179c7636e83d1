"""Deprecated alias of :mod:`geosparse.geometry.normals` (the module moved there): its
public names, re-exported with a :class:`DeprecationWarning` on import."""

import warnings

from .geometry.normals import *  # noqa: F403
from .geometry.normals import __all__  # noqa: F401

warnings.warn(
    "geosparse.normals moved to geosparse.geometry.normals: import from geosparse.geometry",
    DeprecationWarning,
    stacklevel=2,
)
