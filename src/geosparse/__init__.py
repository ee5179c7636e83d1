"""geosparse: realistic, geometry-aware sparse depth for depth completion.

The core (this namespace) needs only NumPy, SciPy, numba and Pillow; PyTorch is imported
only by :mod:`geosparse.torch` and the torch-based backends. :func:`evaluate` (the evaluation
in one call, :mod:`geosparse.evaluation.front`) and :mod:`geosparse.metrics` are loaded when
they are first used, so ``import geosparse`` does not load the evaluation harness.
"""

import importlib

from . import active  # noqa: F401  (registers the active sampler, which uses the backends)
from .backprojection import backproject
from .errors import (
    BackendOutputError,
    CheckpointError,
    ConfigError,
    DepthFileError,
    GeosparseError,
    IntrinsicsError,
    InvalidDepthError,
    InvalidImageError,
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

#: Names of this namespace imported on first use (PEP 562), with the module that holds each.
_LAZY = {"evaluate": ("geosparse.evaluation.front", "evaluate"), "metrics": ("geosparse.metrics", None)}


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module 'geosparse' has no attribute {name!r}")
    module, attribute = _LAZY[name]
    found = importlib.import_module(module)
    return found if attribute is None else getattr(found, attribute)


__all__ = [
    "evaluate",
    "metrics",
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
    "InvalidImageError",
    "BackendOutputError",
]
