"""The scan pattern of a rotating multi-beam LiDAR, projected into a camera with a depth map.

A rig (:class:`LidarRig`) has ``beams`` lasers at elevations spread evenly over ``vfov``
(lowest to highest beam, degrees) that fire every ``azimuth_step`` degrees as the head turns,
from an origin at ``offset`` in the camera frame (x right, y down, z forward, metres), its
rotation axis the camera's −y turned by ``pitch`` about the camera's x axis (positive: the
LiDAR's forward axis tilted down). A return is the nearest surface along each ray (beam i,
azimuth θ_j = phase + j · step) within ``[min_range, max_range]`` of the origin.

The surface is the depth map's: pixel p with depth z is the patch of surface around its point
P = z·K⁻¹(u, v, 1). In the LiDAR's angles (elevation φ, azimuth θ, both in units of the beam
spacing and the azimuth step: node coordinates) the patch covers the parallelogram
``ang(p) + J·δ``, δ ∈ [−½, ½)², J the 2×2 derivative of the angles along the image's columns
and rows, taken from the neighbours on the same surface (relative depth jump ≤
:data:`CONTINUITY`; central differences where both are, else one-sided, else the patch is
taken parallel to the image plane). A ray node inside the parallelogram hits p; a node hit
by several pixels keeps the nearest (occlusion: a nearer surface hides what is behind it from
the LiDAR). The drawn pixels are the pixels hit, each once. Surfaces the LiDAR sees but the
camera does not (hidden behind a nearer object from the camera's viewpoint) are not in the
depth map and give no return; so every return is a pixel the camera sees, with the depth
map's value there.

With the origin at the camera's centre the angles of a pixel do not depend on its depth, and
the rows of points follow the closed-form elevation lines ``v = cy − fy·tan φ_i·√(1 + ((u −
cx)/fx)²)`` on any surface (``tests/test_lidar_sampler.py`` checks a plane to half a pixel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ..errors import ConfigError
from ..intrinsics import Intrinsics

__all__ = ["LidarRig", "LidarScan", "scan", "CONTINUITY", "MAX_NODES"]

#: Relative depth jump |Δz| / min(z) above which two neighbouring pixels are not one surface.
CONTINUITY = 0.1
#: Most ray nodes (beams × azimuth steps over the image) a scan may have.
MAX_NODES = 50_000_000


@dataclass(frozen=True)
class LidarRig:
    """A rotating multi-beam LiDAR and its mounting (see the module doc).

    beams : number of lasers (≥ 1). vfov : (lowest, highest) beam elevation, degrees (equal
    for one beam). azimuth_step : degrees between firings. min_range, max_range : metres from
    the origin. offset : (x, y, z) of the origin in the camera frame, metres. pitch : degrees.
    """

    beams: int = 64
    vfov: tuple[float, float] = (-24.9, 2.0)
    azimuth_step: float = 0.17
    min_range: float = 0.0
    max_range: float = 120.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pitch: float = 0.0

    def __post_init__(self):
        low, high = self.vfov
        if not (
            self.beams >= 1 and -90 < low <= high < 90 and (low < high if self.beams > 1 else low == high)
        ):
            raise ConfigError(
                f"a LiDAR of {self.beams} beams needs a vfov LOW:HIGH in degrees with -90 < LOW <= HIGH "
                f"< 90 (LOW < HIGH for more than one beam, LOW = HIGH for one), got {low:g}:{high:g}"
            )
        if not 0 < self.azimuth_step <= 360:
            raise ConfigError(f"the azimuth step must be in (0, 360] degrees, got {self.azimuth_step:g}")
        if not 0 <= self.min_range < self.max_range:
            raise ConfigError(
                f"the range limits must satisfy 0 <= min_range < max_range, got {self.min_range:g}, "
                f"{self.max_range:g}"
            )
        if not -90 < self.pitch < 90:
            raise ConfigError(f"pitch must be in (-90, 90) degrees, got {self.pitch:g}")

    def elevations(self) -> np.ndarray:
        """(beams,) float64 beam elevations in degrees, lowest first."""
        return np.linspace(self.vfov[0], self.vfov[1], self.beams)

    def beam_spacing(self) -> float:
        """Degrees between neighbouring beams (1 for a single beam: any unit will do)."""
        return (self.vfov[1] - self.vfov[0]) / (self.beams - 1) if self.beams > 1 else 1.0

    def rotation(self) -> np.ndarray:
        """(3, 3) float64 R with ``R @ (P − offset)`` the LiDAR's level coordinates of a camera
        point P (x right, y down, z forward of the LiDAR)."""
        p = math.radians(self.pitch)
        return np.array([[1.0, 0.0, 0.0], [0.0, math.cos(p), -math.sin(p)], [0.0, math.sin(p), math.cos(p)]])


@dataclass(frozen=True)
class LidarScan:
    """The pixels a scan hits: ``flat`` (N,) int64 raster indices, sorted; ``beam`` (N,) int64
    the beam of each (the lowest beam is 0); ``range`` (N,) float64 metres from the origin."""

    flat: np.ndarray
    beam: np.ndarray
    range: np.ndarray


def scan(depth: np.ndarray, intrinsics: Intrinsics, rig: LidarRig, phase: float = 0.0) -> LidarScan:
    """The pixels of ``depth`` ((H, W) float32 metres, 0 = none) that the rays of ``rig``
    hit, with the azimuths at ``phase + j · azimuth_step`` degrees (j any integer)."""
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    radians = math.pi / 180.0
    params = np.array(
        [
            intrinsics.fx,
            intrinsics.fy,
            intrinsics.cx,
            intrinsics.cy,
            rig.vfov[0] * radians,
            rig.beam_spacing() * radians,
            phase * radians,
            rig.azimuth_step * radians,
        ]
    )
    origin = np.asarray(rig.offset, dtype=np.float64)
    rotation = rig.rotation()
    b, a, r = _node_coordinates(depth, params, origin, rotation)
    valid = depth > 0
    if not valid.any():
        return LidarScan(*(np.empty(0, dtype=t) for t in (np.int64, np.int64, np.float64)))
    margin = 2 + _widest_step(a)  # a footprint reaches about one pixel's width beyond its centre
    j_low = math.floor(float(a[valid].min())) - margin
    columns = math.ceil(float(a[valid].max())) + margin - j_low + 1
    if columns * rig.beams > MAX_NODES:
        raise ConfigError(
            f"the scan would have {columns * rig.beams} rays over this image, more than {MAX_NODES}; "
            "use a coarser azimuth step (hres) or fewer beams"
        )
    best_range = np.full((rig.beams, columns), np.inf)
    best_pixel = np.full((rig.beams, columns), -1, dtype=np.int64)
    _cast(depth, params, origin, rotation, b, a, r, j_low, best_range, best_pixel)
    hit = (best_pixel >= 0) & (best_range >= rig.min_range) & (best_range <= rig.max_range)
    beams = np.nonzero(hit)[0]
    pixels, ranges = best_pixel[hit], best_range[hit]
    flat, first = np.unique(pixels, return_index=True)  # a pixel hit by several rays counts once
    return LidarScan(flat, beams[first].astype(np.int64), ranges[first])


def _widest_step(a: np.ndarray) -> int:
    """The largest change of azimuth step between neighbouring pixels of the image, rounded up
    (NaN and seam crossings left out)."""
    steps = [np.abs(np.diff(a, axis=axis)) for axis in (0, 1)]
    finite = [s[np.isfinite(s)] for s in steps]
    widest = max((float(f.max()) for f in finite if f.size), default=1.0)
    return math.ceil(min(widest, float(a.shape[1]))) if math.isfinite(widest) else 1


@numba.njit(cache=True)
def _angles_of(x, y, z, params, origin, rotation):
    """Node coordinates (beam, azimuth step) and range of the camera point (x, y, z)."""
    px, py, pz = x - origin[0], y - origin[1], z - origin[2]
    qx = rotation[0, 0] * px + rotation[0, 1] * py + rotation[0, 2] * pz
    qy = rotation[1, 0] * px + rotation[1, 1] * py + rotation[1, 2] * pz
    qz = rotation[2, 0] * px + rotation[2, 1] * py + rotation[2, 2] * pz
    horizontal = math.sqrt(qx * qx + qz * qz)
    elevation = math.atan2(-qy, horizontal)
    azimuth = math.atan2(qx, qz)
    beam = (elevation - params[4]) / params[5]
    step = (azimuth - params[6]) / params[7]
    return beam, step, math.sqrt(qx * qx + qy * qy + qz * qz)


@numba.njit(cache=True)
def _node_coordinates(depth, params, origin, rotation):
    """(H, W) beam and azimuth-step coordinates and range of every pixel's point (NaN off depth)."""
    h, w = depth.shape
    fx, fy, cx, cy = params[0], params[1], params[2], params[3]
    b = np.full((h, w), np.nan)
    a = np.full((h, w), np.nan)
    r = np.full((h, w), np.nan)
    for row in range(h):
        for col in range(w):
            z = np.float64(depth[row, col])
            if z > 0:
                x, y = (col - cx) / fx * z, (row - cy) / fy * z
                b[row, col], a[row, col], r[row, col] = _angles_of(x, y, z, params, origin, rotation)
    return b, a, r


@numba.njit(cache=True)
def _same_surface(depth, row, col, row2, col2, half_turn_steps, a):
    h, w = depth.shape
    if row2 < 0 or row2 >= h or col2 < 0 or col2 >= w:
        return False
    z, z2 = depth[row, col], depth[row2, col2]
    if not z2 > 0 or abs(z2 - z) > CONTINUITY * min(z, z2):
        return False
    return abs(a[row2, col2] - a[row, col]) < half_turn_steps  # not across the azimuth's seam


@numba.njit(cache=True)
def _derivative(depth, params, origin, rotation, b, a, row, col, dr, dc, half_turn_steps):
    """d(beam, step)/d(pixel) along (dr, dc) at (row, col), from the neighbours on its surface."""
    after = _same_surface(depth, row, col, row + dr, col + dc, half_turn_steps, a)
    before = _same_surface(depth, row, col, row - dr, col - dc, half_turn_steps, a)
    if after and before:
        return (
            0.5 * (b[row + dr, col + dc] - b[row - dr, col - dc]),
            0.5 * (a[row + dr, col + dc] - a[row - dr, col - dc]),
        )
    if after:
        return b[row + dr, col + dc] - b[row, col], a[row + dr, col + dc] - a[row, col]
    if before:
        return b[row, col] - b[row - dr, col - dc], a[row, col] - a[row - dr, col - dc]
    # no neighbour on the surface: the patch parallel to the image plane at the pixel's depth
    z = np.float64(depth[row, col])
    x = (col + dc - params[2]) / params[0] * z
    y = (row + dr - params[3]) / params[1] * z
    nb, na, _ = _angles_of(x, y, z, params, origin, rotation)
    return nb - b[row, col], na - a[row, col]


@numba.njit(cache=True)
def _cast(depth, params, origin, rotation, b, a, r, j_low, best_range, best_pixel):
    """For every ray node inside a pixel's footprint keep the nearest such pixel."""
    h, w = depth.shape
    beams, columns = best_range.shape
    half_turn_steps = math.pi / params[7]
    for row in range(h):
        for col in range(w):
            if not depth[row, col] > 0:
                continue
            bu, au = _derivative(depth, params, origin, rotation, b, a, row, col, 0, 1, half_turn_steps)
            bv, av = _derivative(depth, params, origin, rotation, b, a, row, col, 1, 0, half_turn_steps)
            det = bu * av - bv * au
            if abs(det) < 1e-12:
                continue  # a patch seen edge-on by the LiDAR
            b0, a0 = b[row, col], a[row, col]
            half_b, half_a = 0.5 * (abs(bu) + abs(bv)), 0.5 * (abs(au) + abs(av))
            i_first, i_last = max(0, math.ceil(b0 - half_b)), min(beams - 1, math.floor(b0 + half_b))
            j_first, j_last = math.ceil(a0 - half_a), math.floor(a0 + half_a)
            for i in range(i_first, i_last + 1):
                for j in range(j_first, j_last + 1):
                    db, da = i - b0, j - a0
                    du = (av * db - bv * da) / det  # δ = J⁻¹ (node − ang(p))
                    dv = (bu * da - au * db) / det
                    column = j - j_low
                    if -0.5 <= du < 0.5 and -0.5 <= dv < 0.5 and 0 <= column < columns:
                        if r[row, col] < best_range[i, column]:
                            best_range[i, column] = r[row, col]
                            best_pixel[i, column] = row * w + col
