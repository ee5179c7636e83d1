"""Deprecated alias of :mod:`geosparse.geometry.normals_at` (the module moved there): its
public names, re-exported with a :class:`DeprecationWarning` on import."""

import warnings

from .geometry.normals_at import *  # noqa: F403
from .geometry.normals_at import __all__  # noqa: F401

warnings.warn(
    "geosparse.normals_at moved to geosparse.geometry.normals_at: import from geosparse.geometry",
    DeprecationWarning,
    stacklevel=2,
)
