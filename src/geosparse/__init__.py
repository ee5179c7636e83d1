"""geosparse: realistic, geometry-aware sparse depth for depth completion.

The core (this namespace) needs only NumPy, SciPy, numba and Pillow; PyTorch is imported
only by :mod:`geosparse.torch` and the Marigold-DC backend.
"""

from . import active  # noqa: F401  (registers the active sampler, which uses the backends)
from .backprojection import backproject
from .errors import (
    CheckpointError,
    ConfigError,
    DepthFileError,
    GeosparseError,
    IntrinsicsError,
    InvalidDepthError,
    ModelUnavailableError,
    NotEnoughPixelsError,
    OutputPathError,
    ShapeMismatchError,
    UnknownNameError,
)
from .intrinsics import PRESETS, Intrinsics
from .normals import SurfaceNormals, estimate_normals
from .reliability import reliability
from .samplers import SparseSample, available_samplers, register_sampler, sample

__version__ = "0.1.0"

__all__ = [
    "Intrinsics",
    "PRESETS",
    "backproject",
    "estimate_normals",
    "SurfaceNormals",
    "reliability",
    "sample",
    "SparseSample",
    "register_sampler",
    "available_samplers",
    "GeosparseError",
    "InvalidDepthError",
    "ShapeMismatchError",
    "IntrinsicsError",
    "DepthFileError",
    "NotEnoughPixelsError",
    "UnknownNameError",
    "ConfigError",
    "ModelUnavailableError",
    "CheckpointError",
    "OutputPathError",
]
