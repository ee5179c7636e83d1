"""The evaluation's metrics: :mod:`geosparse.metrics`, where they live and are documented; this
module keeps the names the evaluation's modules (and older code) import from here."""

from ..metrics import *  # noqa: F403  (the same public names, one list of them)
from ..metrics import __all__  # noqa: F401
