"""Photometric augmentation of training images, towards what real RGB-D cameras deliver.

Rendered rooms have clean, noise-free, perfectly exposed colours; a Kinect's or a RealSense's
image is over- or under-exposed, tinted by its white balance, noisy, softened by its optics
and by resizing, compressed, darker in the corners. :func:`photometric` applies a random draw
of each of these to a (3, H, W) float image in [0, 1], and :func:`colour_dropout` sometimes
removes the colour (or the whole image), so the network cannot trust RGB more than it deserves.

Every function takes the random choices from a ``numpy.random.Generator``; the same generator
state gives the same image.
"""

from __future__ import annotations

import io

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

__all__ = [
    "photometric",
    "vignetting",
    "colour_dropout",
    "gaussian_blur",
    "jpeg",
    "PHOTOMETRIC_PROBABILITIES",
]

#: How often each optional effect is applied to a training image.
PHOTOMETRIC_PROBABILITIES = {"blur": 0.3, "noise": 0.5, "jpeg": 0.3, "vignetting": 0.3}
#: Probabilities of a greyscale image and of a blank (mid-grey) image.
GREY_PROBABILITY, BLANK_PROBABILITY = 0.1, 0.03


def photometric(rgb: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """A randomly exposed, white-balanced, blurred, noisy, compressed, vignetted copy.

    rgb : (3, H, W) float32 in [0, 1]. Returns the same shape and range.

    Exposure ×U(0.6, 1.5) and gamma U(0.8, 1.25) on the whole image, white balance ×U(0.85,
    1.15) per channel, contrast ×U(0.8, 1.2) about the mean; then, each with its probability in
    :data:`PHOTOMETRIC_PROBABILITIES`: Gaussian blur (σ U(0.3, 1.5) px), sensor noise
    (signal-dependent shot noise plus read noise, σ up to 0.03), JPEG at quality U(30, 90),
    and vignetting (brightness × (1 − a·r²), r = 1 at the corners, a U(0.1, 0.5)).
    """
    exposure, gamma, contrast = rng.uniform(0.6, 1.5), rng.uniform(0.8, 1.25), rng.uniform(0.8, 1.2)
    balance = torch.from_numpy(rng.uniform(0.85, 1.15, size=3).astype(np.float32)).view(3, 1, 1)
    out = (rgb * float(exposure) * balance).clamp(0.0, 1.0) ** float(gamma)
    mean = out.mean()
    out = ((out - mean) * float(contrast) + mean).clamp(0.0, 1.0)
    if rng.random() < PHOTOMETRIC_PROBABILITIES["blur"]:
        out = gaussian_blur(out, float(rng.uniform(0.3, 1.5)))
    if rng.random() < PHOTOMETRIC_PROBABILITIES["noise"]:
        out = _sensor_noise(out, rng)
    if rng.random() < PHOTOMETRIC_PROBABILITIES["jpeg"]:
        out = jpeg(out, int(rng.integers(30, 91)))
    if rng.random() < PHOTOMETRIC_PROBABILITIES["vignetting"]:
        out = vignetting(out, float(rng.uniform(0.1, 0.5)))
    return out.clamp(0.0, 1.0)


def colour_dropout(rgb: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """(3, H, W) in [0, 1]: greyscale with probability 0.1, blank mid-grey with 0.03, else as is."""
    draw = rng.random()
    if draw < BLANK_PROBABILITY:
        return torch.full_like(rgb, 0.5)
    if draw < BLANK_PROBABILITY + GREY_PROBABILITY:
        grey = 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]
        return grey.expand_as(rgb).clone()
    return rgb


def gaussian_blur(rgb: torch.Tensor, sigma: float) -> torch.Tensor:
    """(3, H, W) blurred by a separable Gaussian of ``sigma`` pixels (edges replicated)."""
    radius = max(1, int(np.ceil(3.0 * sigma)))
    taps = torch.exp(-0.5 * (torch.arange(-radius, radius + 1, dtype=torch.float32) / sigma) ** 2)
    taps = (taps / taps.sum()).to(rgb.dtype)
    x = F.pad(rgb[:, None], (radius, radius, radius, radius), mode="replicate")
    x = F.conv2d(x, taps.view(1, 1, 1, -1))
    x = F.conv2d(x, taps.view(1, 1, -1, 1))
    return x[:, 0]


def jpeg(rgb: torch.Tensor, quality: int) -> torch.Tensor:
    """(3, H, W) in [0, 1] through JPEG compression at ``quality`` (1–95) and back."""
    array = (rgb.permute(1, 2, 0).numpy() * 255.0 + 0.5).astype(np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, format="JPEG", quality=int(quality))
    buffer.seek(0)
    decoded = np.asarray(Image.open(buffer).convert("RGB"), dtype=np.float32) / 255.0
    return torch.from_numpy(np.ascontiguousarray(decoded.transpose(2, 0, 1)))


def _sensor_noise(rgb: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """Shot noise (variance ∝ signal) plus read noise, with their strengths drawn at random."""
    shot, read = rng.uniform(0.0, 0.02), rng.uniform(0.0, 0.01)
    sigma = torch.sqrt(rgb * shot**2 + read**2)
    noise = torch.from_numpy(rng.standard_normal(rgb.shape).astype(np.float32))
    return (rgb + sigma * noise).clamp(0.0, 1.0)


def vignetting(rgb: torch.Tensor, strength: float) -> torch.Tensor:
    """Brightness × (1 − strength · r²), r the distance from the centre, 1 at the corners."""
    h, w = rgb.shape[-2:]
    y = torch.linspace(-1.0, 1.0, h).view(h, 1)
    x = torch.linspace(-1.0, 1.0, w).view(1, w)
    falloff = 1.0 - strength * (x**2 + y**2) / 2.0
    return rgb * falloff.to(rgb.dtype)
