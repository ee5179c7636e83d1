"""Photometric augmentation of the training images (geosparse.learn.augment)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from geosparse.learn.augment import (  # noqa: E402
    colour_dropout,
    gaussian_blur,
    jpeg,
    photometric,
    vignetting,  # noqa: E402
)


def image(seed: int = 0, height: int = 40, width: int = 56) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    smooth = np.linspace(0.2, 0.8, width, dtype=np.float32)[None, None, :].repeat(height, 1).repeat(3, 0)
    return torch.from_numpy(
        np.clip(smooth + 0.1 * rng.standard_normal((3, height, width)), 0, 1).astype(np.float32)
    )


def test_photometric_is_reproducible_in_range_and_varies():
    rgb = image()
    first = photometric(rgb, np.random.default_rng(5))
    again = photometric(rgb, np.random.default_rng(5))
    other = photometric(rgb, np.random.default_rng(6))
    assert torch.equal(first, again) and not torch.allclose(first, other)
    assert first.shape == rgb.shape and first.dtype == torch.float32
    assert float(first.min()) >= 0.0 and float(first.max()) <= 1.0


def test_gaussian_blur_keeps_constants_and_matches_a_direct_sum():
    constant = torch.full((3, 9, 11), 0.4)
    assert torch.allclose(gaussian_blur(constant, 1.0), constant, atol=1e-6)
    impulse = torch.zeros((3, 15, 15))
    impulse[:, 7, 7] = 1.0
    out = gaussian_blur(impulse, 1.2)
    r = np.arange(-4, 5)
    taps = np.exp(-0.5 * (r / 1.2) ** 2)
    taps /= taps.sum()
    np.testing.assert_allclose(out[0, 3:12, 3:12].numpy(), np.outer(taps, taps), atol=1e-6)


def test_jpeg_round_trip_is_close_at_high_quality_and_lossy_at_low():
    rgb = torch.linspace(0.1, 0.9, 64).view(1, 1, 64).repeat(3, 48, 1)
    rgb[0, 10:30, 20:40] = 0.95  # a red square: its edges need the high frequencies
    fine, coarse = jpeg(rgb, 95), jpeg(rgb, 10)
    assert fine.shape == rgb.shape
    fine_error, coarse_error = float((fine - rgb).abs().mean()), float((coarse - rgb).abs().mean())
    assert fine_error < 0.01 and coarse_error > 2 * fine_error, (fine_error, coarse_error)


def test_vignetting_darkens_corners_by_the_stated_factor_and_not_the_centre():
    flat = torch.ones((3, 21, 21))
    out = vignetting(flat, 0.4)
    assert float(out[0, 10, 10]) == pytest.approx(1.0)
    assert float(out[0, 0, 0]) == pytest.approx(0.6)


def test_colour_dropout_gives_grey_blank_or_the_image_at_its_rates():
    rgb = image(2)
    outcomes = {"grey": 0, "blank": 0, "same": 0}
    rng = np.random.default_rng(0)
    for _ in range(4000):
        out = colour_dropout(rgb, rng)
        if torch.equal(out, rgb):
            outcomes["same"] += 1
        elif bool((out == 0.5).all()):
            outcomes["blank"] += 1
        else:
            assert torch.equal(out[0], out[1]) and torch.equal(out[1], out[2])
            outcomes["grey"] += 1
    # binomial sd: grey 0.0047, blank 0.0027 of 4000 draws
    assert outcomes["grey"] / 4000 == pytest.approx(0.10, abs=0.015)
    assert outcomes["blank"] / 4000 == pytest.approx(0.03, abs=0.009)
