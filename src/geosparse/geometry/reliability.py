"""Geometric reliability score of each pixel (docs/method.md, The sampler).

``r_i = cos^β θ_i`` with ``cos θ_i = |n_iᵀ v_i|``, n_i the PCA normal and v_i = p_i/‖p_i‖
the viewing ray. A surface facing the camera scores 1, one seen edge-on scores 0, and a
pixel without a normal scores 0 (it is never sampled). The optional terms of
:mod:`geosparse.geometry.reliability_terms` (curvature, distance, edges, semantic) multiply into it
when asked for; by default none is used.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated, TypedDict

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..intrinsics import IntrinsicsLike
from ..options import Range, check_value, field_annotations
from .normals import DEFAULT_NORMALS, NormalOptions, SurfaceNormals, estimate_normals
from .reliability_terms import DistanceLaw, ReliabilityTerms, SemanticSource

__all__ = ["reliability", "angle_score", "DEFAULT_BETA", "Beta", "ReliabilityOptions"]

#: Default exponent β. The paper gives none; the provisional 2 was replaced by the β sweep
#: (1, 2, 4, 8) on the real Kinect frames: β = 1 had the lowest MAE and RMSE at every K with both
#: the colorization and linear backends (docs/evaluate.md, "β sweep").
DEFAULT_BETA = 1.0
#: The exponent β of cos^β θ: a number >= 1.
Beta = Annotated[float, Range(1)]

#: The options of the score, by name, as the samplers take them: ``beta``, the neighbourhood
#: (the fields of :class:`~geosparse.geometry.normals.NormalOptions`) and the optional terms (the fields
#: of :class:`~geosparse.geometry.reliability_terms.ReliabilityTerms`).
# the functional form, since the keys are the dataclasses' fields (mypy reads only literal keys)
ReliabilityOptions = TypedDict(
    "ReliabilityOptions",
    {"beta": Beta, **field_annotations(NormalOptions), **field_annotations(ReliabilityTerms)},  # type: ignore[misc]
    total=False,
)
#: What each option is when it is not given (:meth:`geosparse.options.OptionSpec.explicit`).
ReliabilityOptions.__option_defaults__ = {  # type: ignore[attr-defined]
    "beta": DEFAULT_BETA,
    **{f.name: f.default for f in dataclasses.fields(NormalOptions) if f.default is not dataclasses.MISSING},
    **{
        f.name: f.default
        for f in dataclasses.fields(ReliabilityTerms)
        if f.default is not dataclasses.MISSING
    },
}


def angle_score(normals: SurfaceNormals, beta: float = DEFAULT_BETA) -> np.ndarray:
    """(H, W) float32 ``cos^β θ`` in [0, 1]; 0 where there is no normal.

    Examples
    --------
    >>> import numpy as np
    >>> from geosparse import Intrinsics
    >>> depth = np.full((4, 5), 2.0, np.float32)  # a wall 2 m in front of the camera
    >>> intr = Intrinsics(fx=2.0, fy=2.0, cx=2.0, cy=1.5)
    >>> from geosparse import estimate_normals
    >>> from geosparse.geometry import angle_score
    >>> angle_score(estimate_normals(depth, intr), beta=2.0)[0, 0].round(4)  # 4 / 10.25
    np.float32(0.3902)
    """
    return normals.view_cosine(check_value(beta, Beta, "beta"))


def reliability(
    depth: ArrayLike | SurfaceNormals,
    intrinsics: IntrinsicsLike | None = None,
    *,
    beta: float = DEFAULT_BETA,
    window: int = DEFAULT_NORMALS.window,
    radius: float | None = DEFAULT_NORMALS.radius,
    min_points: int = DEFAULT_NORMALS.min_points,
    labels: ArrayLike | None = None,
    curvature: float | None = None,
    distance: DistanceLaw | None = None,
    edges: float | None = None,
    edge_threshold: float = ReliabilityTerms.edge_threshold,
    semantic: SemanticSource | None = None,
) -> np.ndarray:
    """The paper's reliability score ``cos^β θ`` of every pixel, times the optional terms.

    Parameters
    ----------
    depth : (H, W) float metres (0 = missing), or precomputed :class:`SurfaceNormals`
        (then ``intrinsics``, ``window``, ``radius`` and ``min_points`` are not used).
    intrinsics : camera intrinsics (needed with a depth map).
    beta : exponent β ≥ 1; larger values favour camera-facing surfaces more strongly.
    window, radius, min_points : the neighbourhood (:class:`~geosparse.geometry.normals.NormalOptions`).
    labels : (H, W) integer class ids, for the semantic term.
    curvature, distance, edges, edge_threshold, semantic : the optional factors of
        :class:`~geosparse.geometry.reliability_terms.ReliabilityTerms` (formulas in
        :mod:`geosparse.geometry.reliability_terms`); all off by default.

    Returns
    -------
    (H, W) float32 in [0, 1], 0 where no normal could be estimated.

    Examples
    --------
    >>> import numpy as np
    >>> from geosparse import Intrinsics
    >>> depth = np.full((4, 5), 2.0, np.float32)  # a wall 2 m in front of the camera
    >>> intr = Intrinsics(fx=2.0, fy=2.0, cx=2.0, cy=1.5)
    >>> from geosparse import reliability
    >>> reliability(depth, intr).round(2)  # cos θ: 1 straight ahead, less towards the corners
    array([[0.62, 0.74, 0.8 , 0.74, 0.62],
           [0.7 , 0.87, 0.97, 0.87, 0.7 ],
           [0.7 , 0.87, 0.97, 0.87, 0.7 ],
           [0.62, 0.74, 0.8 , 0.74, 0.62]], dtype=float32)
    >>> bool((reliability(depth, intr, beta=4.0) <= reliability(depth, intr)).all())
    True
    """
    if isinstance(depth, SurfaceNormals):
        normals = depth
    else:
        if intrinsics is None:
            raise ConfigError("reliability() of a depth map needs the camera intrinsics")
        normals = estimate_normals(depth, intrinsics, window=window, radius=radius, min_points=min_points)
    score = angle_score(normals, beta)
    terms = ReliabilityTerms(curvature, distance, edges, edge_threshold, semantic)
    if terms.active:
        score *= terms.factor(normals, None if labels is None else np.asarray(labels))
    return score
