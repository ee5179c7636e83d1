"""Optional reliability terms the paper lists as future work (docs/method.md, The sampler).

Each term is a per-pixel factor f ∈ [0, 1]; the reliability with terms is the product

    r_i = cos^β θ_i · f_curv,i · f_dist,i · f_edge,i · f_sem,i

of the paper's angle score and the factors that are switched on. Every term is off by
default, so ``reliability()`` and the ``geometry`` sampler stay exactly the paper's
``cos^β θ`` unless a term is asked for.

Terms (formulas; κ, z, d, c are per pixel):

- **curvature** ``γ``: ``f = (1 − 3κ)^γ``, κ = λ1/(λ1+λ2+λ3) ∈ [0, 1/3] the PCA curvature.
  1 on a plane, 0 for an isotropic neighbourhood (a corner or a flying-pixel cloud).
- **distance** ``"kinect"``: ``f = σ_z(z_best)/σ_z(z)`` with the axial Kinect noise of
  Nguyen, Izadi & Lovell 2012, ``σ_z(z) = 0.0012 + 0.0019·(z − 0.4)²`` m (its range part;
  the angle part is what cos^β θ already penalises), and σ_z(z_best) the smallest σ_z of
  the frame's valid pixels, so the best pixel scores 1.
  **distance** ``p`` (a number > 0): the power law ``σ ∝ z^p``, ``f = (z_min/z)^p`` with
  z_min the frame's nearest valid depth (p = 2: noise grows ~z²).
  Both are relative to the frame; for sampling only ratios matter (p_i ∝ r_i).
- **edges** ``w`` (pixels, > 0): ``f = 1 − exp(−d²/(2w²))``, d the Euclidean pixel distance
  to the nearest depth-edge pixel. A valid pixel is an edge pixel when one of its 8
  neighbours is valid and differs from it by more than ``edge_threshold`` · min of the two
  depths (relative jump, default 0.05). Edge pixels score 0; w sets how far the penalty
  reaches (flying pixels and mixed returns sit within a few pixels of an edge). Jumps to
  missing pixels do not count: holes have many causes besides occlusion.
- **semantic** (a table): ``f = T[c]``, the reliability of pixel i's class c in a table
  {class id: value in [0, 1]} (optionally with a ``"default"`` for classes not listed).
  ``"nyu40"`` is the shipped prior for the NYU 40-class grouping (ids 1..40, 0 = unlabelled),
  ``data/semantic_reliability_nyu40.json``; any other JSON file of the form
  ``{"class_id": reliability, ..., "default": value}`` can be given by path, or a dict.
  Labels must be ids of the table: the 894 raw NYU labels first need the 894→40 mapping of
  Gupta et al. 2013 (not shipped; see :func:`table_from_class_names`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, Union

import numpy as np

from ..errors import ConfigError, ShapeMismatchError
from ..options import POSITIVE, Range, check_fields, check_number, check_value
from .normals import SurfaceNormals

__all__ = [
    "ReliabilityTerms",
    "curvature_factor",
    "kinect_axial_sigma",
    "distance_factor",
    "depth_edges",
    "discontinuity_factor",
    "SemanticTable",
    "load_semantic_table",
    "nyu40_class_names",
    "table_from_class_names",
    "semantic_factor",
]

#: Name of the shipped semantic table for NYU's 40-class grouping.
NYU40 = "nyu40"
_NYU40_FILE = "semantic_reliability_nyu40.json"

#: The distance term's law: the Kinect noise model, or the exponent p of (z_min/z)^p.
DistanceLaw = Literal["kinect"] | Annotated[float, POSITIVE]
#: What names a semantic table: ``"nyu40"``, a JSON file, a {class id: value} mapping or a table.
SemanticSource = Union[str, os.PathLike, Mapping, "SemanticTable"]


# ----------------------------------------------------------------------------- curvature
def curvature_factor(curvature: np.ndarray, gamma: float) -> np.ndarray:
    """(H, W) float32 ``(1 − 3κ)^γ`` in [0, 1].

    Parameters
    ----------
    curvature : (H, W) PCA curvature κ ∈ [0, 1/3] (:attr:`SurfaceNormals.curvature`).
    gamma : exponent γ > 0; larger values penalise edges and corners more.
    """
    check_number(gamma, "curvature exponent", POSITIVE)
    flatness = np.clip(1.0 - 3.0 * np.asarray(curvature, dtype=np.float64), 0.0, 1.0)
    return np.power(flatness, gamma).astype(np.float32)


# ----------------------------------------------------------------------------- distance
def kinect_axial_sigma(z: np.ndarray) -> np.ndarray:
    """Kinect v1 axial noise ``σ_z(z) = 0.0012 + 0.0019·(z − 0.4)²`` metres (Nguyen et al. 2012).

    z : depth in metres (any shape). Returns float64 of the same shape.
    """
    z = np.asarray(z, dtype=np.float64)
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


def distance_factor(depth: np.ndarray, law) -> np.ndarray:
    """(H, W) float32 range term in (0, 1], 0 where there is no depth.

    Parameters
    ----------
    depth : (H, W) float metres, 0 = missing.
    law : ``"kinect"`` for σ_z(z_best)/σ_z(z) with :func:`kinect_axial_sigma`, or a number
        p > 0 for the power law (z_min/z)^p.
    """
    depth = np.asarray(depth, dtype=np.float64)
    valid = depth > 0
    out = np.zeros(depth.shape, dtype=np.float32)
    if not valid.any():
        return out
    law = check_value(law, DistanceLaw, "distance")
    z = depth[valid]
    if law == "kinect":
        sigma = kinect_axial_sigma(z)
        out[valid] = sigma.min() / sigma
    else:
        out[valid] = (z.min() / z) ** law
    return out


# ----------------------------------------------------------------------------- discontinuities
def depth_edges(depth: np.ndarray, threshold: float = 0.05) -> np.ndarray:
    """(H, W) bool: valid pixels with an 8-neighbour whose depth jumps by more than
    ``threshold`` times the smaller of the two depths (both valid).

    depth : (H, W) float metres, 0 = missing. threshold : relative jump > 0.
    """
    check_number(threshold, "edge_threshold", POSITIVE)
    depth = np.asarray(depth, dtype=np.float64)
    h, w = depth.shape
    padded = np.pad(depth, 1)
    edges = np.zeros((h, w), dtype=bool)
    centre = depth
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == 0 and dx == 0:
                continue
            other = padded[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
            both = (centre > 0) & (other > 0)
            jump = np.abs(centre - other) > threshold * np.minimum(centre, other)
            edges |= both & jump
    return edges


def discontinuity_factor(depth: np.ndarray, width: float, threshold: float = 0.05) -> np.ndarray:
    """(H, W) float32 ``1 − exp(−d²/(2w²))``, d = pixel distance to the nearest depth edge.

    depth : (H, W) float metres. width : w > 0 in pixels. threshold : see :func:`depth_edges`.
    A frame without edges scores 1 everywhere.
    """
    check_number(width, "edges width", POSITIVE)
    edges = depth_edges(depth, threshold)
    if not edges.any():
        return np.ones(np.shape(depth), dtype=np.float32)
    from scipy import ndimage  # here, so that the reliability score alone does not load SciPy

    distance = ndimage.distance_transform_edt(~edges)
    return (1.0 - np.exp(-(distance**2) / (2.0 * float(width) ** 2))).astype(np.float32)


# ----------------------------------------------------------------------------- semantics
@dataclass(frozen=True)
class SemanticTable:
    """Per-class reliability: ``values`` {class id: r ∈ [0, 1]}, ``default`` for other ids
    (None: an unlisted id is an error)."""

    values: Mapping[int, float]
    default: float | None = None
    source: str = "table"

    def __post_init__(self):
        for key, value in list(self.values.items()) + [("default", self.default)]:
            if value is None and key == "default":
                continue
            check_number(value, f"semantic table {self.source}: reliability of {key!r}", Range(0, 1))

    def lookup(self, class_ids: np.ndarray) -> np.ndarray:
        """float64 reliabilities of ``class_ids`` (any shape of ints)."""
        ids, inverse = np.unique(np.asarray(class_ids), return_inverse=True)
        missing = [int(c) for c in ids if int(c) not in self.values]
        if missing and self.default is None:
            shown = ", ".join(map(str, missing[:10])) + (" ..." if len(missing) > 10 else "")
            raise ConfigError(
                f"semantic table {self.source} has no reliability for class ids {shown}; "
                'add them, or give a "default" value for unlisted classes'
            )
        per_id = np.array([self.values.get(int(c), self.default) for c in ids], dtype=np.float64)
        return per_id[inverse].reshape(np.shape(class_ids))


def _nyu40_document() -> dict:
    text = resources.files("geosparse").joinpath("data", _NYU40_FILE).read_text(encoding="utf-8")
    return json.loads(text)


def nyu40_class_names() -> dict[int, str]:
    """{id: name} of NYU's 40-class grouping (Gupta et al. 2013), ids 1..40."""
    return {int(i): name for i, name in _nyu40_document()["class_ids"].items()}


def table_from_class_names(
    class_names: Mapping[int, str],
    name_table: Mapping[str, float] | None = None,
    default: float | None = None,
) -> SemanticTable:
    """A :class:`SemanticTable` for any label ids, through their 40-class names.

    ``class_names`` maps the ids of a label map to NYU 40-class names, e.g. the 894 raw NYU
    label ids to the names of their 40-class group with the mapping of Gupta et al. 2013;
    ``name_table`` is {name: reliability} (default: the shipped NYU-40 prior). Save
    ``{str(k): v for k, v in table.values.items()}`` as JSON to reuse it from the CLI.
    """
    doc = _nyu40_document()
    names = dict(doc["reliability"]) if name_table is None else dict(name_table)
    unknown = sorted({n for n in class_names.values() if n not in names})
    if unknown:
        raise ConfigError(f"no reliability for class names {unknown}; known names: {sorted(names)}")
    values = {int(i): float(names[n]) for i, n in class_names.items()}
    return SemanticTable(values, default, "from class names")


def load_semantic_table(source: SemanticSource) -> SemanticTable:
    """The semantic table named by ``source``.

    ``source`` : ``"nyu40"`` (the shipped prior, labels in NYU 40-class ids), a path to a JSON
    file ``{"class_id": reliability, ..., "default": value}``, a dict of the same form, or a
    :class:`SemanticTable`.
    """
    if isinstance(source, SemanticTable):
        return source
    if isinstance(source, Mapping):
        return _table_from_mapping(source, "dict")
    if isinstance(source, str) and source.strip().lower() == NYU40:
        doc = _nyu40_document()
        ids = {int(i): doc["reliability"][name] for i, name in doc["class_ids"].items()}
        ids[0] = doc["unlabelled"]["reliability"]
        return SemanticTable(ids, None, NYU40)
    if isinstance(source, (str, Path)):
        path = Path(source)
        if not path.is_file():
            raise ConfigError(f"semantic table {str(path)!r} is not a file; give 'nyu40' or a JSON file path")
        try:
            mapping = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"cannot read semantic table {str(path)!r}: {exc}") from None
        if not isinstance(mapping, dict):
            raise ConfigError(f'semantic table {str(path)!r} must be a JSON object {{"id": reliability}}')
        return _table_from_mapping(mapping, repr(str(path)))
    raise ConfigError(f"semantic must be 'nyu40', a JSON path or a dict, got {type(source).__name__}")


def _table_from_mapping(mapping: Mapping, source: str) -> SemanticTable:
    values: dict[int, float] = {}
    default = None
    for key, value in mapping.items():
        if str(key).strip().lower() == "default":
            default = value
            continue
        try:
            values[int(key)] = value
        except (TypeError, ValueError):
            raise ConfigError(
                f"semantic table {source}: key {key!r} is not an integer class id; "
                "map class names to ids first (geosparse.geometry.reliability_terms.table_from_class_names)"
            ) from None
    return SemanticTable(values, default, source)


def semantic_factor(labels: np.ndarray, table) -> np.ndarray:
    """(H, W) float32 ``T[label]`` for an (H, W) integer label map and a table
    (anything :func:`load_semantic_table` takes)."""
    labels = np.asarray(labels)
    if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
        raise ConfigError(f"labels must be an (H, W) integer class-id map, got {labels.dtype} {labels.shape}")
    return load_semantic_table(table).lookup(labels).astype(np.float32)


# ----------------------------------------------------------------------------- combination
@dataclass(frozen=True)
class ReliabilityTerms:
    """Which optional terms to multiply into cos^β θ (None = off; see the module docstring).

    curvature : γ of (1 − 3κ)^γ. distance : ``"kinect"`` or exponent p. edges : width w in
    pixels. edge_threshold : relative depth jump of an edge. semantic : table source.
    """

    curvature: Annotated[float, POSITIVE] | None = None
    distance: DistanceLaw | None = None
    edges: Annotated[float, POSITIVE] | None = None
    edge_threshold: Annotated[float, POSITIVE] = 0.05
    semantic: object = None

    def __post_init__(self):
        check_fields(self)

    @property
    def active(self) -> bool:
        return any(t is not None for t in (self.curvature, self.distance, self.edges, self.semantic))

    def factor(self, normals: SurfaceNormals, labels: np.ndarray | None = None) -> np.ndarray:
        """(H, W) float32 product of the active factors (all ones when none is active)."""
        depth = normals.points[..., 2]
        total = np.ones(normals.shape, dtype=np.float32)
        if self.curvature is not None:
            total *= curvature_factor(normals.curvature, self.curvature)
        if self.distance is not None:
            total *= distance_factor(depth, self.distance)
        if self.edges is not None:
            total *= discontinuity_factor(depth, self.edges, self.edge_threshold)
        if self.semantic is not None:
            if labels is None:
                raise ConfigError("the semantic term needs a label map (labels=...)")
            if np.shape(labels)[:2] != normals.shape:
                raise ShapeMismatchError(
                    f"labels are {np.shape(labels)[:2]} but the depth is {normals.shape}; "
                    "give labels of the same size"
                )
            total *= semantic_factor(labels, self.semantic)
        return total
