"""``lidar``: the points a rotating multi-beam LiDAR would return, projected into the camera.

``lidar:beams=64,vfov=-24.9:2.0,hres=0.17,...`` scans the frame's depth map with the rig of
:mod:`.lidar_scan` (rows of points along the beams' elevation lines, one point per azimuth step,
range limits, occlusion by nearer surfaces, the LiDAR's offset and pitch in the camera frame)
and returns the pixels hit, with the depth map's values. Options:

- ``beams`` (64), ``vfov=LOW:HIGH`` (``-24.9:2.0`` degrees, lowest to highest beam: the
  Velodyne HDL-64E of KITTI), ``hres`` (azimuth step, 0.17 degrees: the HDL-64E's 1.33 million
  points a second at KITTI's 10 turns a second over 64 lasers; 0.08–0.09 at 5 Hz), ``min_range`` (0 m),
  ``max_range`` (120 m), ``offset=X:Y:Z`` (the LiDAR's origin in the camera frame, metres;
  ``0:0:0``), ``pitch`` (degrees, positive tilts the LiDAR down; 0);
- ``phase``: the azimuth of the first firing, degrees; by default drawn uniformly in
  [0, hres) for every sample (the head's angle when the camera fires is not synchronised);
- ``dropout``: each return is lost with this probability (0); ``weight=geometry`` drops each
  return with probability 1 − r besides, r the reliability cos^β θ (with the geometry options
  and terms): drop-out ∝ 1 − reliability;
- K: as for ``given``, K of the N returns, every K-subset equally likely (K > N raises unless
  ``allow_fewer``); ``all=true`` takes every return, however many (K unused), in raster order.

The depth values are the depth map's at the drawn pixels. A map with holes (a semi-dense GT)
returns nothing through them: scan a dense depth.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np

from ..compat import Unpack
from ..errors import ConfigError, NotEnoughPixelsError, Remedy
from ..geometry import ReliabilityOptions
from ..options import POSITIVE, Range
from .draws import uniform_without_replacement
from .lidar_scan import LidarRig, scan
from .paper import geometry_weights
from .registry import SampleRequest, register_sampler

__all__ = ["rig_from_options", "NumberList"]


class NumberList:
    """An option value ``"a:b:..."`` of ``count`` numbers (for ``Annotated[str, NumberList(n)]``)."""

    def __init__(self, count: int, form: str, example: str):
        self.count, self.form, self.example = count, form, example

    def parse(self, text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in str(text).split(":"))
        except ValueError:
            values = ()
        if len(values) != self.count or not all(np.isfinite(values)):
            raise ConfigError(f"{text!r} must be {self.count} numbers separated by ':', e.g. {self.example}")
        return values

    def admits(self, value) -> bool:
        try:
            self.parse(value)
        except ConfigError:
            return False
        return True

    def __str__(self) -> str:
        return f"{self.form} (e.g. {self.example})"


VFOV = NumberList(2, "LOW:HIGH", "-24.9:2.0")
OFFSET = NumberList(3, "X:Y:Z", "0.06:-0.08:-0.27")
Probability = Annotated[float, Range(0, 1)]


def rig_from_options(
    beams: int = 64,
    vfov: str = "-24.9:2.0",
    hres: float = 0.17,
    min_range: float = 0.0,
    max_range: float = 120.0,
    offset: str = "0:0:0",
    pitch: float = 0.0,
) -> LidarRig:
    """The :class:`~.lidar_scan.LidarRig` of the sampler's options."""
    return LidarRig(beams, VFOV.parse(vfov), hres, min_range, max_range, OFFSET.parse(offset), pitch)


@register_sampler("lidar")
def _lidar(
    request: SampleRequest,
    rng: np.random.Generator,
    *,
    beams: Annotated[int, Range(1)] = 64,
    vfov: Annotated[str, VFOV] = "-24.9:2.0",
    hres: Annotated[float, POSITIVE] = 0.17,
    min_range: Annotated[float, Range(0)] = 0.0,
    max_range: Annotated[float, POSITIVE] = 120.0,
    offset: Annotated[str, OFFSET] = "0:0:0",
    pitch: float = 0.0,
    phase: Annotated[float, Range(0)] | None = None,
    dropout: Probability = 0.0,
    weight: Literal["uniform", "geometry"] = "uniform",
    all: bool = False,
    **geometry: Unpack[ReliabilityOptions],
):
    """The returns of a rotating multi-beam LiDAR's scan (K of them, or ``all``)."""
    if request.intrinsics is None:
        raise ConfigError("the lidar sampler projects a scan pattern into the camera: it needs intrinsics")
    if geometry and weight != "geometry":
        raise ConfigError(f"options {sorted(geometry)} are for weight=geometry; drop them or set it")
    rig = rig_from_options(beams, vfov, hres, min_range, max_range, offset, pitch)
    start = rng.uniform(0.0, hres) if phase is None else phase
    points = scan(request.depth, request.intrinsics, rig, start).flat
    keep = np.ones(points.size, dtype=np.float64) - dropout
    score = None
    if weight == "geometry":
        score = geometry_weights(request, **geometry)
        keep *= score.ravel()[points]  # drop-out ∝ 1 − reliability
    if dropout > 0 or score is not None:
        points = points[rng.random(points.size) < keep]
    if points.size == 0:
        raise NotEnoughPixelsError(
            "the LiDAR's scan hits no pixel of this frame: check the rig (vfov, offset, pitch, "
            "range limits) against the camera, and that the frame has depth where the beams fall"
        )
    if all:
        return points, score
    if request.k > points.size and not request.allow_fewer:
        raise NotEnoughPixelsError(
            f"asked for k={request.k} LiDAR returns but the scan has {points.size} on this frame; "
            f"use lidar:all=true to take every return, a smaller k, or allow_fewer",
            remedies=(Remedy("or allow_fewer", "allow_fewer", "or {flag}"),),
        )
    return uniform_without_replacement(points, min(request.k, points.size), rng), score
