"""The surface geometry of a depth map: back-projection, PCA normals and curvature (the whole
frame or chosen pixels), and the reliability score cos^β θ with its optional terms
(docs/method.md, The sampler).

Modules:

- :mod:`.backprojection`: pixel rays and the camera-frame point cloud;
- :mod:`.pca`: the PCA kernels every estimate is made of (moments, the 3×3 symmetric
  eigen-solver, the camera-facing sign), in numba;
- :mod:`.normals` (front), :mod:`.window`, :mod:`.radius`: the whole frame's normals;
- :mod:`.normals_at`: the normals of chosen pixels only (what the samplers that propose pixels use);
- :mod:`.reliability`, :mod:`.reliability_terms`: the score and its optional factors.

The torch path (:mod:`geosparse.torch.normals`) writes the same formulas with tensors; torch
is optional, so it lives in :mod:`geosparse.torch`.
"""

from .backprojection import backproject, pixel_rays
from .normals import (
    DEFAULT_NORMALS,
    DEGENERACY_RATIO,
    MAX_RADIUS_M,
    NormalOptions,
    SurfaceNormals,
    check_window_fits,
    estimate_normals,
    float32_rays,
)
from .normals_at import view_cosine_at
from .reliability import DEFAULT_BETA, Beta, ReliabilityOptions, angle_score, reliability
from .reliability_terms import ReliabilityTerms, SemanticTable, load_semantic_table

__all__ = [
    "backproject",
    "pixel_rays",
    "estimate_normals",
    "SurfaceNormals",
    "NormalOptions",
    "DEFAULT_NORMALS",
    "DEGENERACY_RATIO",
    "MAX_RADIUS_M",
    "check_window_fits",
    "float32_rays",
    "view_cosine_at",
    "reliability",
    "angle_score",
    "DEFAULT_BETA",
    "Beta",
    "ReliabilityOptions",
    "ReliabilityTerms",
    "SemanticTable",
    "load_semantic_table",
]
