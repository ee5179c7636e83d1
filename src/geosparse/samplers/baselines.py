"""Samplers of the literature and the uniform–geometry mixture (docs/method.md, Other samplers).

- ``bernoulli``: every valid pixel is kept independently with probability p = K/N (N valid
  pixels), the convention of Ma & Karaman 2018 (sparse-to-dense). The count is
  Binomial(N, K/N): K on average, with standard deviation √(K(1 − K/N)); it is **not**
  exactly K (use it to compare with published numbers). Pixels come in raster order.
- ``stereo``: simulated stereo of Ma & Karaman 2018, which measures depth where the image has
  texture: the K valid pixels with the largest Sobel gradient magnitude of the grey image
  blurred by a Gaussian of σ = ``blur`` pixels (ties broken at random), strongest first.
  Needs the RGB image.
- ``mixture``: successive draws without replacement with
  ``p_i ∝ (1 − λ)/N + λ · r_i/Σ_j r_j`` over the N valid pixels, r the geometric
  reliability (with any of its options), λ = ``lam`` ∈ [0, 1]. λ = 0 is ``uniform``,
  λ = 1 is ``geometry`` (in distribution).
"""

from __future__ import annotations

from typing import Annotated

import numpy as np

from ..compat import Unpack
from ..errors import ConfigError, NotEnoughPixelsError
from ..geometry import ReliabilityOptions
from ..options import Range, check_value
from .draws import weighted_without_replacement
from .paper import geometry_weights
from .registry import SampleRequest, register_sampler

__all__ = ["grey_gradient_magnitude", "mixture_weights"]

#: ITU-R BT.601 luma weights of R, G, B.
LUMA = np.array([0.299, 0.587, 0.114])
#: σ in pixels of a Gaussian blur.
Sigma = Annotated[float, Range(0)]
#: The mixture's λ.
Lambda = Annotated[float, Range(0, 1)]


@register_sampler("bernoulli")
def _bernoulli(request: SampleRequest, rng: np.random.Generator):
    """Each valid pixel kept with probability K/N; about K pixels."""
    candidates = np.flatnonzero(request.valid)
    k = request.checked_k(candidates.size)
    keep = rng.random(candidates.size) < (k / candidates.size if k else 0.0)
    return candidates[keep], None


def grey_gradient_magnitude(rgb: np.ndarray, blur: float = 1.0) -> np.ndarray:
    """(H, W) float32 ``√(Gx² + Gy²)`` of the Sobel derivatives of the blurred grey image.

    rgb : (H, W, 3) uint8. blur : σ in pixels of the Gaussian applied to the BT.601 grey
    image (0 = no blur). Units: grey levels per pixel (×8, the Sobel kernel's gain).
    """
    from scipy import ndimage  # here: `sample` with any other sampler need not load SciPy (≈ 0.3 s)

    blur = check_value(blur, Sigma, "blur")
    grey = np.asarray(rgb, dtype=np.float64) @ LUMA
    if blur > 0:
        grey = ndimage.gaussian_filter(grey, blur, mode="nearest")
    gx = ndimage.sobel(grey, axis=1, mode="nearest")
    gy = ndimage.sobel(grey, axis=0, mode="nearest")
    return np.hypot(gx, gy).astype(np.float32)


@register_sampler("stereo")
def _stereo(request: SampleRequest, rng: np.random.Generator, *, blur: Sigma = 1.0):
    """The K valid pixels with the strongest image gradient (simulated stereo)."""
    if request.rgb is None:
        raise ConfigError("the stereo sampler looks at image texture: give the colour image (rgb=..., --rgb)")
    magnitude = grey_gradient_magnitude(request.rgb, blur)
    candidates = np.flatnonzero(request.valid)
    k = request.checked_k(candidates.size)
    # Shuffling first makes the top-k selection pick among equal gradients at random.
    shuffled = candidates[rng.permutation(candidates.size)]
    strength = magnitude.ravel()[shuffled]
    top = np.argpartition(-strength, k - 1)[:k]
    top = top[np.argsort(-strength[top], kind="stable")]
    peak = float(magnitude.max())
    shown = np.where(request.valid, magnitude / peak if peak > 0 else 0.0, 0.0).astype(np.float32)
    return shuffled[top], shown


def mixture_weights(valid: np.ndarray, score: np.ndarray | None, lam: float) -> np.ndarray:
    """(H, W) float64 ``(1 − λ)/N + λ·r/Σr`` on the N valid pixels, 0 elsewhere.

    valid : (H, W) bool. score : (H, W) reliability r ≥ 0 (0 off ``valid``), or None when
    λ = 0. lam : λ ∈ [0, 1]. The weights sum to 1.
    """
    lam = check_value(lam, Lambda, "lam")
    weights = np.zeros(valid.shape, dtype=np.float64)
    weights[valid] = (1.0 - lam) / np.count_nonzero(valid)
    if lam > 0:
        total = float(np.sum(score, dtype=np.float64))
        if total <= 0:
            raise NotEnoughPixelsError(
                "no pixel has a positive reliability, so the mixture's reliability part is undefined"
            )
        weights += lam * np.asarray(score, dtype=np.float64) / total
    return weights


@register_sampler("mixture")
def _mixture(
    request: SampleRequest,
    rng: np.random.Generator,
    *,
    lam: Lambda = 0.5,
    **geometry_options: Unpack[ReliabilityOptions],
):
    """Draws ∝ (1 − λ)·uniform + λ·reliability; λ = 0 needs no intrinsics."""
    if not request.valid.any():
        request.checked_k(0)
        return np.empty(0, dtype=np.int64), None
    score = geometry_weights(request, **geometry_options) if lam != 0 else None
    if score is None and geometry_options:
        raise ConfigError(f"options {sorted(geometry_options)} have no effect with lam=0; drop them")
    weights = mixture_weights(request.valid, score, lam)
    k = request.checked_k(int(np.count_nonzero(weights > 0)), "pixels with a positive weight")
    return weighted_without_replacement(weights.ravel(), k, rng), weights.astype(np.float32)
