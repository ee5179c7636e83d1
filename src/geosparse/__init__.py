"""geosparse: realistic, geometry-aware sparse depth for depth completion.

The core (this namespace) needs only NumPy, SciPy, numba and Pillow; PyTorch is imported
only by :mod:`geosparse.torch` and the torch-based backends. :func:`evaluate` (the evaluation
in one call, :mod:`geosparse.evaluation.front`) and :mod:`geosparse.metrics` are loaded when
they are first used, so ``import geosparse`` does not load the evaluation harness.
"""

import importlib

from . import active  # noqa: F401  (registers the active sampler, which uses the backends)
from . import reliability as _reliability_alias  # noqa: F401  (before the function takes its name)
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
from .geometry import SurfaceNormals, backproject, estimate_normals, reliability
from .intrinsics import PRESETS, Intrinsics
from .samplers import DEFAULT_SAMPLER, SparseSample, available_samplers, register_sampler, sample

__version__ = "0.1.0"

#: Names of this namespace imported on first use (PEP 562), with the module that holds each.
_LAZY = {"evaluate": ("geosparse.evaluation.front", "evaluate"), "metrics": ("geosparse.metrics", None)}
#: The modules that moved into :mod:`geosparse.geometry`: ``geosparse.normals`` and the like
#: still resolve (to modules that re-export the moved ones with a DeprecationWarning).
_MOVED_MODULES = ("backprojection", "normals", "normals_at", "reliability_terms")


def __getattr__(name: str):
    if name in _MOVED_MODULES:
        return importlib.import_module(f"{__name__}.{name}")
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
    "DEFAULT_SAMPLER",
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
