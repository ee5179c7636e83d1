"""Synthetic scenes: exact ray casting against analytic geometry, occlusion, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image
from scipy import ndimage

from geosparse import backproject, estimate_normals
from geosparse.datasets import open_dataset
from geosparse.errors import ConfigError
from geosparse.intrinsics import Intrinsics
from geosparse.scenes import (
    DARK,
    GLASS,
    LABEL_IDS,
    LABEL_NAMES,
    MATERIAL_NAMES,
    Box,
    Cylinder,
    Plane,
    Sphere,
    StructuredLightSensor,
    camera_rotation,
    generate_scene,
    render_scene,
    slab,
)
from geosparse.scenes.figures import save_scene_png

INTR = Intrinsics.preset("nyu").resized(160, 120)
CAM = np.array([5.0, 1.0, 1.5])  # camera at (5, 1) on the floor plan, 1.5 m high
ROOM = (10.0, 5.0, 3.0)  # back wall at y = 5: 4 m in front of the camera


def room(size=ROOM) -> list:
    lx, ly, hz = size
    return [
        Plane(np.array([0.0, 0, 0]), np.array([0.0, 0, 1]), LABEL_IDS["floor"]),
        Plane(np.array([0.0, 0, hz]), np.array([0.0, 0, -1]), LABEL_IDS["ceiling"]),
        Plane(np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), LABEL_IDS["wall"]),
        Plane(np.array([lx, 0, 0]), np.array([-1.0, 0, 0]), LABEL_IDS["wall"]),
        Plane(np.array([0.0, 0, 0]), np.array([0.0, 1, 0]), LABEL_IDS["wall"]),
        Plane(np.array([0.0, ly, 0]), np.array([0.0, -1, 0]), LABEL_IDS["wall"]),
    ]


def render(prims, pitch=0.0):
    """Level camera looking along world +y (camera x = world x, camera y = world −z)."""
    return render_scene(prims, INTR, camera_rotation(0.0, pitch), CAM, np.array([5.0, 2.5, 2.9]))


def rays():
    u = (np.arange(INTR.width) - INTR.cx) / INTR.fx
    v = (np.arange(INTR.height) - INTR.cy) / INTR.fy
    return np.meshgrid(u, v)


def world_points(scene):
    """Camera-frame back-projection of the scene's depth, mapped to world coordinates."""
    p = backproject(scene.depth, scene.intrinsics).astype(np.float64)
    return p @ scene.camera_rotation.T + scene.camera_position


def test_empty_room_depth_and_normals_match_the_planes():
    scene = render(room())
    xn, yn = rays()
    lx, ly, hz = ROOM
    # For each pixel the analytic depth of every plane it can reach; the nearest one is seen.
    with np.errstate(divide="ignore"):
        candidates = np.stack(
            [
                np.where(yn > 0, CAM[2] / yn, np.inf),  # floor: camera y (down) reaches the height
                np.where(yn < 0, (CAM[2] - hz) / yn, np.inf),  # ceiling
                np.where(xn < 0, -CAM[0] / xn, np.inf),  # wall x = 0
                np.where(xn > 0, (lx - CAM[0]) / xn, np.inf),  # wall x = lx
                np.full(xn.shape, ly - CAM[1]),  # back wall, fronto-parallel
            ]
        )
    np.testing.assert_allclose(scene.depth, candidates.min(axis=0), rtol=1e-5)
    normals_cam = np.array([[0, -1, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, -1]], float)
    np.testing.assert_allclose(scene.normals, normals_cam[candidates.argmin(axis=0)], atol=1e-6)
    floor = candidates.argmin(axis=0) == 0
    assert floor.any() and np.all(scene.labels[floor] == LABEL_IDS["floor"])
    assert np.all(scene.labels[candidates.argmin(axis=0) == 4] == LABEL_IDS["wall"])


def test_box_front_face_is_fronto_parallel_at_the_right_depth():
    box = slab([5.0, 3.0, 1.5], [0.6, 0.4, 0.5], 0.0, LABEL_IDS["cabinet"], DARK)
    scene = render(room() + [box])
    seen = scene.labels == LABEL_IDS["cabinet"]
    # front face at y = 2.8 → 1.8 m ahead; its silhouette is the projected rectangle
    xn, yn = rays()
    expected = (np.abs(xn * 1.8) <= 0.3) & (np.abs(yn * 1.8) <= 0.25)
    assert np.array_equal(seen, expected)
    np.testing.assert_allclose(scene.depth[seen], 1.8, rtol=1e-6)
    np.testing.assert_allclose(scene.normals[seen], [[0, 0, -1]] * int(seen.sum()), atol=1e-6)
    assert np.all(scene.material[seen] == DARK)


def test_sphere_and_cylinder_points_lie_on_their_surfaces_with_radial_normals():
    sphere = Sphere(np.array([4.3, 3.5, 1.6]), 0.5, LABEL_IDS["object"])
    cylinder = Cylinder(np.array([5.8, 3.0, 0.0]), 0.3, 1.2, LABEL_IDS["lamp"])
    scene = render(room() + [sphere, cylinder], pitch=0.3)
    pw = world_points(scene)
    normals_w = scene.normals.astype(np.float64) @ scene.camera_rotation.T
    on_sphere = scene.labels == LABEL_IDS["object"]
    assert on_sphere.sum() > 100
    radius = np.linalg.norm(pw[on_sphere] - sphere.centre, axis=1)
    np.testing.assert_allclose(radius, 0.5, atol=2e-5)
    np.testing.assert_allclose(normals_w[on_sphere], (pw[on_sphere] - sphere.centre) / 0.5, atol=1e-4)
    on_cyl = scene.labels == LABEL_IDS["lamp"]
    top = on_cyl & (np.abs(pw[..., 2] - 1.2) < 1e-4)
    side = on_cyl & ~top
    assert top.sum() > 20 and side.sum() > 100  # the camera looks down on the top cap
    rho = np.hypot(pw[side][:, 0] - 5.8, pw[side][:, 1] - 3.0)
    np.testing.assert_allclose(rho, 0.3, atol=2e-5)
    np.testing.assert_allclose(normals_w[top], [[0, 0, 1]] * int(top.sum()), atol=1e-6)
    radial = np.stack([pw[side][:, 0] - 5.8, pw[side][:, 1] - 3.0, np.zeros(int(side.sum()))], axis=1) / 0.3
    np.testing.assert_allclose(normals_w[side], radial, atol=1e-4)
    # normals face the camera
    q = np.stack([*rays(), np.ones((INTR.height, INTR.width))], axis=-1)
    assert np.all(np.einsum("hwc,hwc->hw", scene.normals, q) < 0)


def test_occlusion_order_nearest_surface_wins():
    near = slab([5.0, 2.5, 1.5], [0.5, 0.1, 0.5], 0.0, LABEL_IDS["table"])
    far = Sphere(np.array([5.1, 3.5, 1.5]), 0.6, LABEL_IDS["object"])
    both = render(room() + [far, near])
    alone_near, alone_far = render(room() + [near]), render(room() + [far])
    np.testing.assert_array_equal(both.depth, np.minimum(alone_near.depth, alone_far.depth))
    overlap = (alone_near.labels == LABEL_IDS["table"]) & (alone_far.labels == LABEL_IDS["object"])
    assert overlap.sum() > 50
    assert np.all(both.labels[overlap] == LABEL_IDS["table"])
    # the sphere still shows around the box
    assert np.any(both.labels == LABEL_IDS["object"])


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["box", "sphere", "cylinder"]),
            st.floats(3.0, 7.0),
            st.floats(2.0, 4.5),
            st.floats(0.1, 2.5),
            st.floats(0.05, 0.8),
            st.floats(-1.5, 1.5),
        ),
        min_size=1,
        max_size=4,
    )
)
def test_depth_is_the_pixelwise_minimum_over_objects(specs):
    def make(kind, x, y, z, size, yaw):
        if kind == "box":
            return slab([x, y, z], [size, size * 0.7, size * 1.3], yaw, LABEL_IDS["cabinet"])
        if kind == "sphere":
            return Sphere(np.array([x, y, z]), size, LABEL_IDS["object"])
        return Cylinder(np.array([x, y, z - size]), size / 2, 2 * size, LABEL_IDS["lamp"])

    objects = [make(*s) for s in specs]
    together = render(room() + objects, pitch=0.2)
    separate = [render(room() + [obj], pitch=0.2).depth for obj in objects]
    np.testing.assert_allclose(together.depth, np.minimum.reduce(separate), rtol=1e-12)


def test_generated_scene_is_deterministic_and_well_formed():
    a = generate_scene(7, width=160, height=120)
    b = generate_scene(7, width=160, height=120)
    c = generate_scene(8, width=160, height=120)
    for name in ("rgb", "depth", "normals", "material", "labels"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.depth, c.depth)
    assert a.rgb.shape == (120, 160, 3) and a.rgb.dtype == np.uint8
    assert a.depth.dtype == np.float32 and a.normals.dtype == np.float32
    assert np.all(a.depth > 0)
    np.testing.assert_allclose(np.linalg.norm(a.normals, axis=2), 1.0, atol=1e-5)
    assert set(np.unique(a.material)) <= set(MATERIAL_NAMES)
    assert set(np.unique(a.labels)) <= set(LABEL_NAMES) - {0}
    assert a.intrinsics.width == 160 and a.intrinsics.height == 120


def test_generated_scenes_have_furniture_occlusions_and_all_materials():
    materials, labels, edges = set(), set(), []
    for seed in range(8):
        s = generate_scene(seed, width=160, height=120)
        materials |= set(np.unique(s.material).tolist())
        labels |= set(np.unique(s.labels).tolist())
        jump = np.abs(np.diff(s.depth, axis=1)) > 0.1
        edges.append(jump.mean())
        assert len({int(i) for i in np.unique(s.primitive_index)}) >= 8  # room faces + furniture seen
        assert s.rgb.std() > 20  # textures and shading, not flat colour
    assert materials == set(MATERIAL_NAMES)
    assert {LABEL_IDS["wall"], LABEL_IDS["floor"]} <= labels and len(labels) >= 8
    assert min(edges) > 0.002


def test_true_normals_agree_with_pca_normals_of_the_true_depth():
    scene = generate_scene(3, width=160, height=120)
    est = estimate_normals(scene.depth, scene.intrinsics, window=5)
    cos = np.abs(np.einsum("hwc,hwc->hw", est.normals, scene.normals))
    # windows that see one flat face only: PCA of exact points recovers the face's normal
    idx = scene.primitive_index
    one_face = (ndimage.maximum_filter(idx, 5) == idx) & (ndimage.minimum_filter(idx, 5) == idx)
    for c in range(3):
        n = scene.normals[..., c]
        one_face &= (ndimage.maximum_filter(n, 5) - ndimage.minimum_filter(n, 5)) < 1e-6
    flat = np.isin(idx, [i for i, p in enumerate(scene.primitives) if isinstance(p, (Plane, Box))])
    inside = one_face & flat & est.valid
    inside[:2], inside[-2:], inside[:, :2], inside[:, -2:] = False, False, False, False
    assert inside.sum() > 5000
    assert np.min(cos[inside]) > 0.999


def test_custom_intrinsics_and_bad_size():
    s = generate_scene(1, width=64, height=48, intrinsics="60,60,32,24")
    assert s.depth.shape == (48, 64) and s.intrinsics.fx == 60
    with pytest.raises(ConfigError):
        generate_scene(1, width=4, height=48)


def test_glass_is_in_the_true_depth_and_rgb_shows_what_is_behind():
    pane = slab([5.0, 3.0, 1.5], [1.0, 0.01, 1.0], 0.0, LABEL_IDS["glass partition"], GLASS)
    with_glass, without = render(room() + [pane]), render(room())
    seen = with_glass.material == GLASS
    np.testing.assert_allclose(with_glass.depth[seen], 1.995, rtol=1e-5)
    diff = np.abs(with_glass.rgb.astype(int) - without.rgb.astype(int))[seen]
    assert diff.mean() < 40  # mostly the wall behind, faintly tinted


def test_synthetic_dataset_protocols():
    gt = open_dataset("synthetic", frames=3, seed=5, protocol="gt", width=96, height=72)
    sensor = open_dataset("synthetic", frames=5, seed=5, protocol="sensor", width=96, height=72)
    assert len(gt) == 3 and len(sensor) == 5
    f_gt, f_sensor = gt[1], sensor[1]
    np.testing.assert_array_equal(f_gt.gt, f_sensor.gt)  # frame i does not depend on `frames`
    np.testing.assert_array_equal(f_gt.depth, f_gt.gt)
    assert (f_sensor.depth == 0).any() and not np.array_equal(f_sensor.depth, f_sensor.gt)
    np.testing.assert_array_equal(f_sensor.depth, f_sensor.extra["raw"])
    assert f_gt.labels.shape == (72, 96) and f_gt.extra["normals"].shape == (72, 96, 3)
    assert f_gt.extra["material"].shape == (72, 96) and f_gt.rgb.shape == (72, 96, 3)
    assert gt[-1].id == gt[2].id != gt[0].id
    assert gt.ids == [gt[i].id for i in range(3)]
    with pytest.raises(IndexError):
        gt[3]
    with pytest.raises(ConfigError):
        open_dataset("synthetic", protocol="lidar")
    with pytest.raises(ConfigError):
        open_dataset("synthetic", frames=2, no_such_option=1)


def test_scene_picture_is_written(tmp_path):
    scene = generate_scene(4, width=96, height=72)
    raw = StructuredLightSensor().simulate(scene, np.random.default_rng(0))
    path = save_scene_png(tmp_path / "scene.png", scene, raw, title="scene 4")
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size[0] > 600
