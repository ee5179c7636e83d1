"""Deprecated alias of :mod:`geosparse.testing` (the Marigold test double moved there)."""

import warnings

from ..testing import EMBED_DIM, toy_pipeline

__all__ = ["toy_pipeline", "EMBED_DIM"]

warnings.warn(
    "geosparse.completion.marigold_toy moved to geosparse.testing", DeprecationWarning, stacklevel=2
)
