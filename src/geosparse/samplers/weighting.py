"""What the spreading samplers (:mod:`.stratified`, :mod:`.poisson_disk`) draw by: all valid
pixels alike, or their reliability (``weight=geometry``)."""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..errors import ConfigError
from ..geometry import ReliabilityOptions
from .paper import geometry_weights
from .registry import SampleRequest

__all__ = ["Weight", "pixel_weights", "drawable_weights"]

#: How pixels are weighted: all alike, or by their reliability.
Weight = Literal["uniform", "geometry"]


def pixel_weights(
    request: SampleRequest, weight: Weight, geometry_options: ReliabilityOptions
) -> np.ndarray | None:
    """(H, W) float32 reliability for ``weight="geometry"``, None for ``"uniform"``."""
    if weight == "geometry":
        return geometry_weights(request, **geometry_options)
    if geometry_options:
        raise ConfigError(
            f"options {sorted(geometry_options)} only apply with weight=geometry; "
            "add weight=geometry or drop them"
        )
    return None


def drawable_weights(request: SampleRequest, weights: np.ndarray | None) -> tuple[np.ndarray, int, str]:
    """The (H, W) C-contiguous weights the kernels draw by (the reliability, or 1 on the valid
    pixels as uint8), the number of drawable pixels and what they are called."""
    if weights is None:
        valid = np.ascontiguousarray(request.valid).view(np.uint8)
        return valid, int(np.count_nonzero(valid)), "valid pixels"
    weights = np.ascontiguousarray(weights)
    return weights, int(np.count_nonzero(weights > 0)), "pixels with a positive reliability"
