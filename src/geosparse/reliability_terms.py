"""Deprecated alias of :mod:`geosparse.geometry.reliability_terms` (the module moved there): its
public names, re-exported with a :class:`DeprecationWarning` on import."""

import warnings

from .geometry.reliability_terms import *  # noqa: F403
from .geometry.reliability_terms import __all__  # noqa: F401

warnings.warn(
    "geosparse.reliability_terms moved to geosparse.geometry.reliability_terms: "
    "import from geosparse.geometry",
    DeprecationWarning,
    stacklevel=2,
)
