"""Alias of :mod:`geosparse.geometry.reliability` (the module moved there): its public names,
re-exported without a warning. The package imports this module itself, because its name is
also the function :func:`geosparse.reliability`, which must stay bound on the package
(``from geosparse.reliability import angle_score`` keeps working; prefer
``from geosparse.geometry import angle_score``)."""

from .geometry.reliability import *  # noqa: F403
from .geometry.reliability import __all__  # noqa: F401
