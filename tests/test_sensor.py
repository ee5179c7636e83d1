"""Structured-light sensor model: each effect against its formula."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geosparse.errors import ConfigError
from geosparse.intrinsics import Intrinsics
from geosparse.scenes import (
    DARK,
    GLASS,
    LABEL_IDS,
    METAL,
    Plane,
    Sphere,
    camera_rotation,
    generate_scene,
    render_scene,
    slab,
)
from geosparse.scenes.sensor import (
    StructuredLightSensor,
    correlated_uniform,
    nguyen_axial_sigma,
    nguyen_lateral_sigma_px,
    quantisation_step,
)

INTR = Intrinsics.preset("nyu").resized(160, 120)
WALL = LABEL_IDS["wall"]

#: everything off: the raw depth is the true depth wherever the sensor returns
IDEAL = dict(
    projector_shadow=False,
    lateral_noise=False,
    axial_noise=False,
    quantise=False,
    flying_pixel_prob=0.0,
    grazing_mid_deg=89.0,
    grazing_width_deg=0.01,
    far_dropout_mid_m=100.0,
)


def wall_scene(distance: float, extra=(), intrinsics=INTR, material=0):
    """A level camera at the origin of a huge room whose back wall is ``distance`` ahead."""
    cam = np.array([0.0, 0.0, 0.0])
    planes = [
        Plane(np.array([0.0, distance, 0]), np.array([0.0, -1, 0]), WALL, material),
        Plane(np.array([0.0, -50, 0]), np.array([0.0, 1, 0]), WALL),
        Plane(np.array([-50.0, 0, 0]), np.array([1.0, 0, 0]), WALL),
        Plane(np.array([50.0, 0, 0]), np.array([-1.0, 0, 0]), WALL),
        Plane(np.array([0.0, 0, -50]), np.array([0.0, 0, 1]), LABEL_IDS["floor"]),
        Plane(np.array([0.0, 0, 50]), np.array([0.0, 0, -1]), LABEL_IDS["ceiling"]),
    ]
    return render_scene(
        planes + list(extra), intrinsics, camera_rotation(0.0, 0.0), cam, np.array([0.0, 0.0, 3.0])
    )


@pytest.mark.parametrize("z", [0.8, 1.5, 2.5, 3.5, 4.5])
def test_noise_on_a_fronto_parallel_plane_follows_nguyen(z):
    intr = Intrinsics.preset("nyu").resized(320, 240)
    scene = wall_scene(z, intrinsics=intr)
    sensor = StructuredLightSensor(projector_shadow=False, dropout_correlation_px=0.0)
    raw = sensor.simulate(scene, np.random.default_rng(0)).astype(np.float64)
    valid = raw > 0
    assert valid.mean() > 0.95
    rms = np.sqrt(np.mean((raw[valid] - z) ** 2))  # quantisation included, as in Nguyen's data
    expected = 0.0012 + 0.0019 * (z - 0.4) ** 2
    assert abs(rms / expected - 1) < 0.15


def test_axial_sigma_formula_and_grazing_term():
    np.testing.assert_allclose(nguyen_axial_sigma(2.0, math.radians(30)), 0.0012 + 0.0019 * 1.6**2)
    theta = math.radians(75)
    extra = 0.0001 / math.sqrt(2.0) * theta**2 / (math.pi / 2 - theta) ** 2
    np.testing.assert_allclose(nguyen_axial_sigma(2.0, theta), 0.0012 + 0.0019 * 1.6**2 + extra)
    np.testing.assert_allclose(nguyen_lateral_sigma_px(theta), 0.8 + 0.035 * theta / (math.pi / 2 - theta))


def test_quantisation_steps_match_z2_over_fb_over_8():
    # the floor seen by a tilted camera covers a continuous range of depths
    scene = generate_scene(0, width=160, height=120)
    sensor = StructuredLightSensor(**{**IDEAL, "quantise": True})
    raw = sensor.simulate(scene, np.random.default_rng(1)).astype(np.float64)
    levels = np.unique(raw[raw > 0])
    fb = 580.0 * 0.075
    disparity_eighths = fb / levels * 8
    np.testing.assert_allclose(disparity_eighths, np.round(disparity_eighths), atol=1e-3)
    steps = np.diff(levels)
    consecutive = np.diff(np.round(disparity_eighths)) == -1
    assert consecutive.sum() > 50
    expected = levels[:-1] ** 2 / fb / 8
    np.testing.assert_allclose(steps[consecutive], expected[consecutive], rtol=0.03)
    np.testing.assert_allclose(quantisation_step(2.0), 4 / (580 * 0.075) / 8)


@pytest.mark.parametrize("offset", [0.075, -0.075])
def test_projector_shadow_falls_on_the_side_away_from_the_projector(offset):
    box = slab([0.0, 1.5, 0.0], [0.4, 0.2, 0.4], 0.0, LABEL_IDS["cabinet"])  # front face at z = 1.4
    scene = wall_scene(3.0, extra=[box])
    sensor = StructuredLightSensor(**{**IDEAL, "projector_shadow": True, "projector_offset_m": offset})
    raw = sensor.simulate(scene, np.random.default_rng(0))
    holes = raw == 0
    rows = np.flatnonzero((scene.labels == LABEL_IDS["cabinet"]).any(axis=1))
    box_cols = np.flatnonzero((scene.labels == LABEL_IDS["cabinet"]).any(axis=0))
    left, right = box_cols[0], box_cols[-1]
    mid = rows[len(rows) // 2]
    # predicted width of the shadow on the wall in pixels: f·b·(1/z_box − 1/z_wall)
    width = INTR.fx * 0.075 * (1 / 1.4 - 1 / 3.0)
    shadow_cols = np.flatnonzero(holes[mid])
    assert shadow_cols.size > 0 and np.all(scene.labels[mid, shadow_cols] == WALL)
    if offset > 0:
        assert shadow_cols.max() == left - 1 and not holes[mid, right + 1 :].any()
    else:
        assert shadow_cols.min() == right + 1 and not holes[mid, :left].any()
    assert abs(shadow_cols.size - width) <= 1.0
    assert not holes[scene.labels == LABEL_IDS["cabinet"]].any()


def test_grazing_return_probability_formula():
    sensor = StructuredLightSensor(grazing_mid_deg=70.0, grazing_width_deg=4.0)
    theta = np.array([0.0, 66.0, 70.0, 74.0, 90.0])
    expected = [
        1 / (1 + math.exp(-70 / 4)),
        math.e / (1 + math.e),
        0.5,
        1 / (1 + math.e),
        1 / (1 + math.exp(5)),
    ]
    np.testing.assert_allclose(sensor.grazing_return_prob(theta), expected, rtol=1e-12)


def test_dropout_fraction_follows_the_grazing_curve():
    intr = Intrinsics.preset("nyu").resized(320, 240)
    ball = Sphere(np.array([0.0, 2.5, 0.0]), 1.0, LABEL_IDS["object"])  # shows every incidence angle
    scene = wall_scene(6.0, extra=[ball], intrinsics=intr)
    sensor = StructuredLightSensor(
        **{**IDEAL, "grazing_mid_deg": 60.0, "grazing_width_deg": 6.0}, dropout_correlation_px=0.0
    )
    on_ball = scene.labels == LABEL_IDS["object"]
    v, u = np.mgrid[0:240, 0:320]
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones((240, 320))], axis=-1)
    cos = np.abs(np.einsum("hwc,hwc->hw", scene.normals, rays)) / np.linalg.norm(rays, axis=-1)
    theta = np.degrees(np.arccos(np.clip(cos, 0, 1)))
    holes = np.zeros(scene.shape)
    for seed in range(4):
        holes += sensor.simulate(scene, np.random.default_rng(seed)) == 0
    holes /= 4
    for lo in range(0, 90, 10):
        sel = on_ball & (theta >= lo) & (theta < lo + 10)
        # hole probability logistic((θ − 60°)/6°), written out here rather than asked of the sensor
        expected = np.mean(1 / (1 + np.exp(-(theta[sel] - 60.0) / 6.0)))
        n = 4 * sel.sum()
        assert n > 400
        assert abs(holes[sel].mean() - expected) < 4 * math.sqrt(expected * (1 - expected) / n) + 0.01, lo


def test_materials_dark_metal_and_glass():
    intr = Intrinsics.preset("nyu").resized(320, 240)
    sensor = StructuredLightSensor(
        **IDEAL, dark_return_prob=0.3, metal_return_prob=0.6, glass_behind_prob=0.5
    )
    for material, expected in ((DARK, 0.3), (METAL, 0.6)):
        raw = sensor.simulate(wall_scene(2.0, intrinsics=intr, material=material), np.random.default_rng(0))
        assert abs((raw > 0).mean() - expected) < 0.06
    pane = slab([0.0, 1.0, 0.0], [5.0, 0.01, 5.0], 0.0, LABEL_IDS["glass partition"], GLASS)
    scene = wall_scene(2.0, extra=[pane], intrinsics=intr)
    assert np.all(scene.material == GLASS)
    raw = sensor.simulate(scene, np.random.default_rng(0))
    returned = raw > 0
    np.testing.assert_allclose(raw[returned], 2.0, rtol=1e-6)  # the wall behind, never the glass
    assert abs(returned.mean() - 0.5) < 0.12


def test_working_range():
    sensor = StructuredLightSensor(**IDEAL, max_range_m=10.0)
    assert not sensor.simulate(wall_scene(0.45), np.random.default_rng(0)).any()
    assert not sensor.simulate(wall_scene(10.5), np.random.default_rng(0)).any()
    assert (sensor.simulate(wall_scene(2.0), np.random.default_rng(0)) > 0).all()
    far = StructuredLightSensor(**{**IDEAL, "far_dropout_mid_m": 7.0, "far_dropout_width_m": 0.5})
    np.testing.assert_allclose(far.range_return_prob([7.0, 7.5]), [0.5, 1 / (1 + math.e)])
    raw = far.simulate(wall_scene(7.5), np.random.default_rng(0))
    assert abs((raw > 0).mean() - 1 / (1 + math.e)) < 0.03


def test_lateral_noise_and_flying_pixels_act_at_depth_edges_only():
    box = slab([0.0, 1.5, 0.0], [0.6, 0.2, 0.6], 0.0, LABEL_IDS["cabinet"])
    # lateral noise is ~0.8 px of the 640×480 IR camera: visible at 320×240, not at 160×120
    scene = wall_scene(3.0, extra=[box], intrinsics=Intrinsics.preset("nyu").resized(320, 240))
    near_edge = np.zeros(scene.shape, dtype=bool)
    jump = np.abs(np.diff(scene.depth, axis=1)) > 0.5
    near_edge[:, 1:] |= jump
    near_edge[:, :-1] |= jump
    jump = np.abs(np.diff(scene.depth, axis=0)) > 0.5
    near_edge[1:] |= jump
    near_edge[:-1] |= jump
    flying = StructuredLightSensor(**{**IDEAL, "flying_pixel_prob": 1.0})
    raw = flying.simulate(scene, np.random.default_rng(0))
    changed = raw != scene.depth
    assert changed.any() and np.all(near_edge[changed])
    assert np.all((raw[changed] > 1.4) & (raw[changed] < 3.0))  # between the two surfaces
    lateral = StructuredLightSensor(**{**IDEAL, "lateral_noise": True})
    raw = lateral.simulate(scene, np.random.default_rng(0))
    changed = raw != scene.depth
    assert changed.sum() > 20
    # fronto-parallel faces: a displaced pixel only shows another depth across an edge
    dist = np.full(scene.shape, np.inf)
    rows, cols = np.nonzero(near_edge)
    for v, u in zip(*np.nonzero(changed), strict=True):
        dist[v, u] = np.min(np.hypot(rows - v, cols - u))
    assert np.all(dist[changed] <= 6)
    assert set(np.unique(raw)) <= {np.float32(1.4), np.float32(3.0)}


def test_determinism_and_options():
    scene = generate_scene(2, width=96, height=72)
    sensor = StructuredLightSensor()
    a = sensor.simulate(scene, np.random.default_rng(3))
    b = sensor.simulate(scene, np.random.default_rng(3))
    c = sensor.simulate(scene, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.dtype == np.float32 and a.shape == (72, 96)
    with pytest.raises(ConfigError):
        StructuredLightSensor(dark_return_prob=1.5)
    with pytest.raises(ConfigError):
        StructuredLightSensor(projector_offset_m=0.0)
    with pytest.raises(ConfigError):
        StructuredLightSensor.from_options(baseline=0.1)
    with pytest.raises(ConfigError):
        sensor.simulate(scene, 3)


@settings(max_examples=10, deadline=None)
@given(st.floats(0.0, 4.0), st.integers(0, 2**32 - 1))
def test_correlated_uniform_has_uniform_marginals(sigma, seed):
    u = correlated_uniform((120, 160), sigma, np.random.default_rng(seed))
    assert u.min() >= 0 and u.max() <= 1
    # effective sample size shrinks with correlation: tolerance from ~4πσ² pixels per blob
    n_eff = u.size / max(1.0, 4 * math.pi * sigma**2)
    assert abs(u.mean() - 0.5) < 5 * math.sqrt(1 / 12 / n_eff)
    assert abs(np.mean(u < 0.25) - 0.25) < 5 * math.sqrt(0.25 * 0.75 / n_eff)
    if sigma > 1:
        neighbour = np.corrcoef(u[:, 1:].ravel(), u[:, :-1].ravel())[0, 1]
        assert neighbour > 0.5
