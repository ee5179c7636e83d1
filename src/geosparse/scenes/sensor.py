"""A structured-light depth sensor (Kinect v1-like) simulated on a synthetic scene.

:meth:`StructuredLightSensor.simulate` turns the exact geometry of a
:class:`~geosparse.scenes.Scene` into the raw depth such a sensor would return: float32
metres, 0 = no return. The effects, in the order they are applied, and where their
parameters come from (docs/method.md, How real sensors fail unless noted):

1. **Transparent materials** — glass returns what is behind it with probability
   ``glass_behind_prob`` and nothing otherwise (the pattern passes through, or is lost).
2. **Projector shadow** — the projector sits ``projector_offset_m`` along the camera's +x
   axis (positive: to the right, as seen from the sensor; Kinect v1's baseline ≈ 7.5 cm);
   a point the projector cannot see (a second ray cast from the projector) returns nothing.
   Shadows therefore fall on the side of foreground objects away from the projector (the
   left side in the image for a positive offset), as in the real frames in ``data/rgbd``
   (``scripts/sensor_realism.py`` counts shadow-width hole runs on each side).
3. **Lateral noise** — each pixel measures the surface at a laterally displaced pixel,
   displacement ~ N(0, σ_L(θ)) with σ_L(θ) = 0.8 + 0.035·θ/(π/2 − θ) IR pixels
   (Nguyen, Izadi & Lovell 2012); at depth edges this makes them ragged.
4. **Mixed (flying) pixels** — a pixel next to a depth jump of more than
   ``edge_jump_m`` returns, with probability ``flying_pixel_prob``, a depth between the two
   surfaces (the correlation window straddles the edge).
5. **Working range** — no return outside [``min_range_m``, ``max_range_m``], and a return
   probability that falls off smoothly beyond ``far_dropout_mid_m`` (weak pattern).
6. **Grazing incidence** — return probability 1 − logistic((θ − θ₅₀)/w), θ₅₀ =
   ``grazing_mid_deg`` (≈ 70–80° in docs/method.md, How real sensors fail), w = ``grazing_width_deg``.
7. **Dark and specular materials** — return probability ``dark_return_prob`` and
   ``metal_return_prob`` (weak or mirrored-away pattern).
   Effects 5–7 multiply into one return probability per pixel; the random decision uses a
   spatially correlated uniform field (correlation ``dropout_correlation_px``) so holes
   come in blobs, as the sensor's block matching makes them, while each pixel keeps its
   exact marginal probability.
8. **Axial noise** — Gaussian, spatially correlated over ``noise_correlation_px`` (real
   raw depth is locally terraced), with σ_z(z, θ) = 0.0012 + 0.0019·(z − 0.4)² m, plus
   0.0001/√z · θ²/(π/2 − θ)² m for θ > 60° (Nguyen et al. 2012). Their model was fitted
   to the sensor's (quantised) output, so by default the added noise is reduced by the
   quantisation variance Δ²/12 and the *output* has the Nguyen standard deviation.
9. **Disparity quantisation** — disparity d = f·b/z rounded to 1/``subpixel`` px
   (Kinect: 1/8), so depth comes in steps Δ ≈ z²/(f·b)/8.

θ is the incidence angle between the true surface normal and the camera ray. Pixel-valued
parameters refer to the sensor's own IR camera (``focal_px``, 640×480); they are scaled by
``scene.intrinsics.fx / focal_px`` for scenes of another resolution.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np
from scipy import ndimage, special

from ..errors import ConfigError
from .render import Scene
from .surfaces import DARK, GLASS, METAL

__all__ = [
    "StructuredLightSensor",
    "nguyen_axial_sigma",
    "nguyen_lateral_sigma_px",
    "quantisation_step",
    "correlated_normal",
    "correlated_uniform",
]


def nguyen_axial_sigma(z: np.ndarray, theta: np.ndarray | float = 0.0) -> np.ndarray:
    """Axial noise σ_z in metres of a Kinect v1 at depth ``z`` (m) and incidence ``theta`` (rad).

    Nguyen, Izadi & Lovell 2012: 0.0012 + 0.0019·(z − 0.4)², plus 0.0001/√z · θ²/(π/2 − θ)²
    beyond θ = 60°.
    """
    z = np.asarray(z, dtype=np.float64)
    theta = np.minimum(np.asarray(theta, dtype=np.float64), np.deg2rad(89.5))
    sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        grazing = 0.0001 / np.sqrt(z) * theta**2 / (math.pi / 2 - theta) ** 2
    return np.where(theta > math.pi / 3, sigma + grazing, sigma)


def nguyen_lateral_sigma_px(theta: np.ndarray | float) -> np.ndarray:
    """Lateral noise σ_L in IR pixels at incidence ``theta`` (rad): 0.8 + 0.035·θ/(π/2 − θ)."""
    theta = np.minimum(np.asarray(theta, dtype=np.float64), np.deg2rad(89.5))
    return 0.8 + 0.035 * theta / (math.pi / 2 - theta)


def quantisation_step(z, focal_px: float = 580.0, baseline_m: float = 0.075, subpixel: int = 8):
    """Depth step (m) between neighbouring disparity levels at depth ``z``: z²/(f·b)/subpixel."""
    return np.asarray(z, dtype=np.float64) ** 2 / (focal_px * baseline_m) / subpixel


@dataclass(frozen=True)
class StructuredLightSensor:
    """Parameters of the simulated structured-light sensor (see the module docstring).

    The grazing, material and far-range defaults were tuned so that the hole fraction per
    incidence-angle and distance bin of simulated frames approaches that of the real Kinect
    frames in ``data/rgbd`` (``scripts/sensor_realism.py``); the rest are the published values.

    Each effect can be switched off (``projector_shadow``, ``lateral_noise``, ``axial_noise``,
    ``quantise``, probabilities of 1 / 0) to study it alone. Angles in degrees, lengths in
    metres, pixel quantities in IR pixels at ``focal_px``.
    """

    #: projector position along the camera's +x axis; |value| is the baseline b.
    projector_offset_m: float = 0.075
    #: IR camera focal length (Kinect v1 ≈ 580 px at 640×480).
    focal_px: float = 580.0
    #: disparity resolution 1/subpixel px (Kinect v1: 1/8).
    subpixel: int = 8
    min_range_m: float = 0.5
    max_range_m: float = 10.0
    #: return probability 1 − logistic((z − mid)/width) beyond the comfortable range.
    far_dropout_mid_m: float = 9.0
    far_dropout_width_m: float = 0.5
    grazing_mid_deg: float = 84.0
    grazing_width_deg: float = 2.5
    dark_return_prob: float = 0.4
    metal_return_prob: float = 0.5
    glass_behind_prob: float = 0.5
    dropout_correlation_px: float = 2.0
    #: the disparity of neighbouring pixels comes from overlapping correlation windows, so
    #: their errors are correlated: real raw Kinect depth is locally terraced, not rough.
    noise_correlation_px: float = 3.0
    edge_jump_m: float = 0.05
    flying_pixel_prob: float = 0.3
    projector_shadow: bool = True
    lateral_noise: bool = True
    axial_noise: bool = True
    #: Nguyen's σ_z describes the quantised output: subtract Δ²/12 from the added noise.
    noise_includes_quantisation: bool = True
    quantise: bool = True

    def __post_init__(self) -> None:
        if self.focal_px <= 0 or self.subpixel < 1 or int(self.subpixel) != self.subpixel:
            raise ConfigError(
                f"focal_px must be > 0 and subpixel a positive integer, got {self.focal_px}, {self.subpixel}"
            )
        if self.projector_offset_m == 0:
            raise ConfigError("projector_offset_m must be non-zero: structured light needs a baseline")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ConfigError(
                f"need 0 <= min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}"
            )
        for name in ("dark_return_prob", "metal_return_prob", "glass_behind_prob", "flying_pixel_prob"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"{name} is a probability in [0, 1], got {value}")
        for name in ("grazing_width_deg", "far_dropout_width_m"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")
        if self.dropout_correlation_px < 0 or self.noise_correlation_px < 0 or self.edge_jump_m <= 0:
            raise ConfigError("dropout_correlation_px and noise_correlation_px must be >= 0, edge_jump_m > 0")

    @classmethod
    def from_options(cls, **options) -> StructuredLightSensor:
        """Build from keyword options, rejecting unknown names with the list of known ones."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ConfigError(
                f"unknown sensor option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        return cls(**options)

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def baseline_m(self) -> float:
        return abs(self.projector_offset_m)

    # ------------------------------------------------------------------ curves
    def grazing_return_prob(self, theta_deg) -> np.ndarray:
        """Return probability at incidence angle(s) ``theta_deg`` (all other effects aside)."""
        x = (np.asarray(theta_deg, dtype=np.float64) - self.grazing_mid_deg) / self.grazing_width_deg
        return special.expit(-x)

    def range_return_prob(self, z) -> np.ndarray:
        """Return probability at depth(s) ``z`` in metres (hard working range and far fall-off)."""
        z = np.asarray(z, dtype=np.float64)
        inside = (z >= self.min_range_m) & (z <= self.max_range_m)
        return np.where(inside, special.expit(-(z - self.far_dropout_mid_m) / self.far_dropout_width_m), 0.0)

    def quantisation_step(self, z) -> np.ndarray:
        return quantisation_step(z, self.focal_px, self.baseline_m, self.subpixel)

    # ------------------------------------------------------------------ simulation
    def simulate(self, scene: Scene, rng: np.random.Generator) -> np.ndarray:
        """Raw depth of ``scene`` as this sensor measures it.

        Parameters
        ----------
        scene : a :class:`~geosparse.scenes.Scene` (true depth, normals, materials, geometry).
        rng : ``numpy.random.Generator``; the same generator state gives the same output.

        Returns
        -------
        (H, W) float32 metres, 0 = no return.
        """
        if not isinstance(rng, np.random.Generator):
            raise ConfigError("simulate() needs a numpy.random.Generator (np.random.default_rng(seed))")
        h, w = scene.shape
        scale = scene.intrinsics.fx / self.focal_px  # scene pixels per IR pixel
        z, normals, material, returns = self._seen_surface(scene, rng)
        theta = _incidence(scene, normals)
        if self.projector_shadow:
            returns &= ~self.shadow_mask(scene, np.where(returns, z, 0.0))
        if self.lateral_noise:
            src = _lateral_sources(theta, nguyen_lateral_sigma_px(theta) * scale, rng)
            z, theta, material, returns = (
                z.ravel()[src],
                theta.ravel()[src],
                material.ravel()[src],
                returns.ravel()[src],
            )
            z, theta, material, returns = (a.reshape(h, w) for a in (z, theta, material, returns))
        if self.flying_pixel_prob > 0:
            z = _mix_edges(z, returns, self.edge_jump_m, self.flying_pixel_prob, rng)
        prob = self.range_return_prob(z) * self.grazing_return_prob(np.rad2deg(theta))
        prob = prob * np.where(material == DARK, self.dark_return_prob, 1.0)
        prob = prob * np.where(material == METAL, self.metal_return_prob, 1.0)
        u = correlated_uniform((h, w), self.dropout_correlation_px * scale, rng)
        returns &= u < prob
        if self.axial_noise:
            sigma = nguyen_axial_sigma(z, theta)
            if self.quantise and self.noise_includes_quantisation:
                sigma = np.sqrt(np.maximum(sigma**2 - self.quantisation_step(z) ** 2 / 12.0, 0.0))
            z = z + sigma * correlated_normal((h, w), self.noise_correlation_px * scale, rng)
        if self.quantise:
            z = self.quantised(z)
        return np.where(returns & (z > 0), z, 0.0).astype(np.float32)

    def quantised(self, z: np.ndarray) -> np.ndarray:
        """Depth rounded to the nearest disparity level d = k/subpixel px, d = f·b/z."""
        fb = self.focal_px * self.baseline_m
        with np.errstate(divide="ignore", invalid="ignore"):
            levels = np.round(fb / z * self.subpixel)
            return np.where((z > 0) & (levels > 0), fb * self.subpixel / levels, 0.0)

    def shadow_mask(self, scene: Scene, z: np.ndarray | None = None) -> np.ndarray:
        """(H, W) bool: pixels whose surface point (at depth ``z``, default the true depth)
        the projector cannot see, by casting a ray from the projector to each point.

        Glass does not block the projector (it is transparent to the pattern).
        """
        z = scene.depth.astype(np.float64) if z is None else np.asarray(z, dtype=np.float64)
        q = scene.pixel_q()
        zf = z.ravel()
        has = zf > 0
        points = np.concatenate([q * zf[:, None], zf[:, None]], axis=1)[has]
        origin = np.array([self.projector_offset_m, 0.0, 0.0])
        rel = points - origin
        hits = scene.cast(origin, rel[:, :2] / rel[:, 2:3], see_through_glass=True)
        # blocked: the projector's ray meets something clearly in front of the point
        blocked = hits.t < rel[:, 2] * (1 - 1e-4) - 1e-4
        mask = np.zeros(zf.shape, dtype=bool)
        mask[np.flatnonzero(has)[blocked]] = True
        return mask.reshape(z.shape)

    def _seen_surface(self, scene: Scene, rng: np.random.Generator):
        """Depth, normals and material of the surface the pattern lands on, and the
        return mask after the glass decision."""
        z = scene.depth.astype(np.float64).copy()
        normals = scene.normals.astype(np.float64).copy()
        material = scene.material.astype(np.int64).copy()
        returns = np.ones(z.shape, dtype=bool)
        glass = np.flatnonzero(material.ravel() == GLASS)
        if glass.size:
            behind = scene.cast(np.zeros(3), scene.pixel_q()[glass], see_through_glass=True)
            # one decision per glass pixel, correlated so a pane is seen through in patches
            u = correlated_uniform(z.shape, 6.0 * scene.intrinsics.fx / self.focal_px, rng).ravel()[glass]
            through = (u < self.glass_behind_prob) & np.isfinite(behind.t)
            z.ravel()[glass] = np.where(through, behind.t, 0.0)
            normals.reshape(-1, 3)[glass] = np.where(
                through[:, None], behind.normals, normals.reshape(-1, 3)[glass]
            )
            material.ravel()[glass] = np.where(through, behind.material, GLASS)
            returns.ravel()[glass] = through
        return z, normals, material, returns


def _incidence(scene: Scene, normals: np.ndarray) -> np.ndarray:
    """(H, W) float64 angle (rad) between ``normals`` and the camera rays of the scene's pixels."""
    q = scene.pixel_q().reshape(*scene.shape, 2)
    ray_norm = np.sqrt(q[..., 0] ** 2 + q[..., 1] ** 2 + 1.0)
    cos = np.abs(normals[..., 0] * q[..., 0] + normals[..., 1] * q[..., 1] + normals[..., 2]) / ray_norm
    return np.arccos(np.clip(cos, 0.0, 1.0))


def _lateral_sources(theta: np.ndarray, sigma_px: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(H, W) flat index of the pixel each pixel measures, displaced by N(0, σ²) in u and v."""
    h, w = theta.shape
    dv = np.rint(rng.standard_normal((h, w)) * sigma_px).astype(np.int64)
    du = np.rint(rng.standard_normal((h, w)) * sigma_px).astype(np.int64)
    rows = np.clip(np.arange(h)[:, None] + dv, 0, h - 1)
    cols = np.clip(np.arange(w)[None, :] + du, 0, w - 1)
    return rows * w + cols


def _mix_edges(z: np.ndarray, returns: np.ndarray, jump_m: float, prob: float, rng) -> np.ndarray:
    """Replace, with probability ``prob``, the depth of pixels beside a jump larger than
    ``jump_m`` by a uniform mix of their depth and that of the neighbour across the jump."""
    h, w = z.shape
    zv = np.where(returns, z, np.nan)
    best_jump = np.zeros((h, w))
    partner = z.copy()
    padded = np.pad(zv, 1, constant_values=np.nan)
    for dv, du in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        nb = padded[1 + dv : 1 + dv + h, 1 + du : 1 + du + w]
        jump = np.abs(nb - zv)
        larger = np.nan_to_num(jump, nan=0.0) > best_jump
        best_jump = np.where(larger, jump, best_jump)
        partner = np.where(larger, nb, partner)
    edge = (best_jump > jump_m) & (rng.random((h, w)) < prob)
    alpha = rng.random((h, w))
    return np.where(edge, z + alpha * (partner - z), z)


def correlated_normal(shape: tuple[int, int], sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """(H, W) float64 field with standard normal marginals and Gaussian spatial correlation.

    White Gaussian noise is blurred with a normalised Gaussian kernel of standard deviation
    ``sigma_px`` (periodic boundaries, so the field is stationary) and divided by its exact
    standard deviation, the norm of the kernel.
    """
    white = rng.standard_normal(shape)
    if sigma_px < 0.3:
        return white
    radius = int(math.ceil(3 * sigma_px))
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (x / sigma_px) ** 2)
    kernel /= kernel.sum()
    field = white
    for axis in (0, 1):
        if shape[axis] < kernel.size:
            raise ConfigError(f"image of {shape} is too small for a correlation of {sigma_px:.1f} px")
        field = ndimage.correlate1d(field, kernel, axis=axis, mode="wrap")
    return field / float(np.sum(kernel**2))


def correlated_uniform(shape: tuple[int, int], sigma_px: float, rng: np.random.Generator) -> np.ndarray:
    """(H, W) float64 field with uniform(0, 1) marginals: :func:`correlated_normal` mapped
    through the normal CDF."""
    return special.ndtr(correlated_normal(shape, sigma_px, rng))
