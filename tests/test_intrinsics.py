import json

import numpy as np
import pytest

from geosparse import Intrinsics
from geosparse.errors import DepthFileError, IntrinsicsError, UnknownNameError


def test_presets():
    nyu = Intrinsics.preset("nyu")
    assert (nyu.fx, nyu.cy) == (518.857901, 253.736166)
    assert Intrinsics.preset("NYU-depth").fx == 582.624482
    crop = Intrinsics.preset("nyu-crop")
    assert (crop.width, crop.height) == (304, 228)
    assert crop.cx == pytest.approx(325.582449 / 2 - 8) and crop.fy == pytest.approx(519.469611 / 2)
    assert (
        Intrinsics.preset("tum")
        == Intrinsics.preset("primesense")
        == Intrinsics(525, 525, 319.5, 239.5, 640, 480)
    )
    with pytest.raises(UnknownNameError, match="choose one of"):
        Intrinsics.preset("kinect2")


@pytest.mark.parametrize(
    "bad",
    [
        dict(fx=0),
        dict(fy=-1),
        dict(cx=np.nan),
        dict(cy=np.inf),
        dict(fx="a"),
        dict(width=0),
        dict(height=2.5),
    ],
)
def test_validation(bad):
    args = dict(fx=500, fy=500, cx=320, cy=240, width=640, height=480) | bad
    with pytest.raises(IntrinsicsError):
        Intrinsics(**args)


def test_parse_string_and_files(tmp_path):
    assert Intrinsics.parse("500,501,320.5,240") == Intrinsics(500, 501, 320.5, 240)
    assert Intrinsics.parse("500,501,320.5,240,640,480").width == 640
    for bad in ("500,501,320", "a,b,c,d"):
        with pytest.raises(IntrinsicsError):
            Intrinsics.parse(bad)
    txt = tmp_path / "K.txt"
    txt.write_text("518.8 0 325.5\n0 519.4 253.7\n0 0 1\n")
    assert Intrinsics.parse(txt) == Intrinsics(518.8, 519.4, 325.5, 253.7)
    o3d = tmp_path / "cam.json"
    o3d.write_text(
        json.dumps(
            {"width": 640, "height": 480, "intrinsic_matrix": [525.0, 0, 0, 0, 526.0, 0, 319.5, 239.5, 1]}
        )
    )
    assert Intrinsics.from_file(o3d) == Intrinsics(525, 526, 319.5, 239.5, 640, 480)
    skew = tmp_path / "skew.txt"
    skew.write_text("500 3 320 0 500 240 0 0 1")
    with pytest.raises(IntrinsicsError, match="skew"):
        Intrinsics.from_file(skew)
    short = tmp_path / "short.txt"
    short.write_text("500 0 320 0 500")
    with pytest.raises(IntrinsicsError, match="9"):
        Intrinsics.from_file(short)
    with pytest.raises(DepthFileError):
        Intrinsics.from_file(tmp_path / "missing.txt")
    with pytest.raises(IntrinsicsError, match="neither"):
        Intrinsics.parse("no-such-camera")


def test_scaled_and_cropped_keep_rays():
    k = Intrinsics(500, 480, 319.5, 239.5, 640, 480)
    half = k.resized(320, 240)
    # pixel centres: u=0.5 at half size is the centre of original pixels 0 and 1 (u=0.5)
    u_full, u_half = 100.5, 50.0
    assert (u_full - k.cx) / k.fx == pytest.approx((u_half - half.cx) / half.fx)
    assert (half.width, half.height) == (320, 240)
    plain = k.scaled(0.5, centre_aligned=False)
    assert plain.cx == pytest.approx(319.5 / 2)
    crop = k.cropped(8, 6, 624, 468)
    assert (crop.cx, crop.cy, crop.width) == (311.5, 233.5, 624)
    with pytest.raises(IntrinsicsError):
        k.check_image((479, 640))


def full_ray(k, u, v):
    return (u - k.cx) / k.fx, (v - k.cy) / k.fy


def test_every_pixel_keeps_its_ray_through_resize_scale_and_crop():
    k = Intrinsics(500, 480, 319.2, 241.7, 640, 480)
    u, v = np.meshgrid(np.arange(0, 160.0), np.arange(0, 90.0))
    # area resizing by sx, sy: the centre of new pixel u covers old coordinate (u + 0.5)/sx − 0.5
    for new, sx, sy in ((k.resized(160, 90), 0.25, 90 / 480), (k.scaled(0.25, 0.5), 0.25, 0.5)):
        np.testing.assert_allclose(
            full_ray(new, u, v), full_ray(k, (u + 0.5) / sx - 0.5, (v + 0.5) / sy - 0.5), rtol=0, atol=1e-12
        )
    plain = k.scaled(0.25, 0.5, centre_aligned=False)
    np.testing.assert_allclose(full_ray(plain, u, v), full_ray(k, u / 0.25, v / 0.5), rtol=0, atol=1e-12)
    crop = k.cropped(8, 6, 624, 468)
    np.testing.assert_allclose(full_ray(crop, u, v), full_ray(k, u + 8, v + 6), rtol=0, atol=1e-12)
    assert (crop.width, crop.height) == (624, 468) and k.resized(160, 90).height == 90
    np.testing.assert_array_equal(k.matrix, [[500, 0, 319.2], [0, 480, 241.7], [0, 0, 1]])
