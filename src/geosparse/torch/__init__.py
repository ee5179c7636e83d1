"""PyTorch integration of geosparse (install with the ``geosparse[torch]`` extra).

* :class:`SparseDepthTransform` adds sparse depth to the sample dicts of a data pipeline,
  reproducibly under multi-worker loading; :class:`FrameDataset` turns any geosparse dataset
  into a :class:`torch.utils.data.Dataset` of tensors.
* :func:`estimate_normals`, :func:`reliability` and :func:`sample` are batched (B, H, W)
  versions of the NumPy path's window mode, on CPU or CUDA, with the same definitions;
  :func:`sample` also draws ``stratified`` and ``poisson-disk`` (the recommended
  ``poisson-disk:weight=geometry``) with the NumPy samplers' laws (:mod:`.spatial`).

Importing :mod:`geosparse` never imports torch; only this subpackage does. Importing it
selects numba's fork-safe threading layer, so that forked DataLoader workers can run the
NumPy path's parallel kernels (see :mod:`geosparse.torch._workers`).
"""

from ._workers import prefer_fork_safe_numba
from .data import FrameDataset, frame_to_tensors
from .normals import BatchNormals, backproject, estimate_normals
from .reliability import angle_score, reliability
from .sampling import SAMPLERS, BatchSample, sample, weighted_without_replacement
from .transforms import SparseDepthTransform

# none of the imports above starts numba's threads, so the choice still applies
prefer_fork_safe_numba()

__all__ = [
    "SparseDepthTransform",
    "FrameDataset",
    "frame_to_tensors",
    "BatchNormals",
    "backproject",
    "estimate_normals",
    "angle_score",
    "reliability",
    "BatchSample",
    "sample",
    "SAMPLERS",
    "weighted_without_replacement",
]
