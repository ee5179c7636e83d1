"""The optional reliability terms against their formulas, and their wiring into reliability()/geometry."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geosparse import ConfigError, Intrinsics, ShapeMismatchError, estimate_normals, reliability, sample
from geosparse.geometry import DEFAULT_BETA, angle_score
from geosparse.geometry.reliability_terms import (
    ReliabilityTerms,
    SemanticTable,
    curvature_factor,
    depth_edges,
    discontinuity_factor,
    distance_factor,
    kinect_axial_sigma,
    load_semantic_table,
    nyu40_class_names,
    semantic_factor,
    table_from_class_names,
)
from geosparse.samplers.draws import weighted_without_replacement


def wavy_scene(h=16, w=20, seed=0):
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:h, 0:w]
    depth = (1.2 + 0.4 * np.sin(cols / 3.0) + 0.3 * (rows > h // 2)).astype(np.float32)
    depth[rng.random((h, w)) < 0.1] = 0
    return depth, Intrinsics(fx=w, fy=w, cx=(w - 1) / 2, cy=(h - 1) / 2)


# ----------------------------------------------------------------------------- curvature
def test_curvature_factor_formula():
    kappa = np.array([[0.0, 1 / 6], [1 / 3, 0.3]])
    np.testing.assert_allclose(curvature_factor(kappa, 2.0), [[1.0, 0.25], [0.0, (1 - 0.9) ** 2]], atol=1e-6)
    np.testing.assert_allclose(curvature_factor(kappa, 0.5), np.sqrt(1 - 3 * kappa), atol=1e-6)
    for bad in (0, "2", True, float("inf")):
        with pytest.raises(ConfigError, match="curvature exponent"):
            curvature_factor(kappa, bad)


def test_factors_are_float32_and_clip_rounded_curvature():
    # PCA curvature may leave [0, 1/3] by a rounding error: the factor stays in [0, 1], no NaN
    kappa = np.array([[-1e-7, 1 / 3 + 1e-7]])
    np.testing.assert_array_equal(curvature_factor(kappa, 0.5), [[1.0, 0.0]])
    assert curvature_factor(kappa, 2.0).dtype == np.float32
    depth = np.ones((3, 4), dtype=np.float32)
    depth[:, 2:] = 2.0
    for factor in (
        discontinuity_factor(depth, 1.0),
        discontinuity_factor(np.ones((3, 4)), 1.0),
        distance_factor(depth, 2),
        distance_factor(depth, "kinect"),
        semantic_factor(np.ones((3, 4), dtype=int), {1: 1}),
    ):
        assert factor.dtype == np.float32 and factor.shape == (3, 4)
    assert kinect_axial_sigma(np.array([1.0], dtype=np.float32)).dtype == np.float64


# ----------------------------------------------------------------------------- distance
def test_kinect_sigma_formula():
    np.testing.assert_allclose(
        kinect_axial_sigma(np.array([0.4, 1.4, 3.4])), [0.0012, 0.0031, 0.0012 + 0.0019 * 9]
    )


def test_distance_factor_kinect_and_power_law():
    depth = np.array([[1.0, 2.0], [0.0, 4.0]], dtype=np.float32)
    sigma = lambda z: 0.0012 + 0.0019 * (z - 0.4) ** 2  # noqa: E731
    expected = np.array([[1.0, sigma(1) / sigma(2)], [0.0, sigma(1) / sigma(4)]])
    np.testing.assert_allclose(distance_factor(depth, "kinect"), expected, rtol=1e-6)
    np.testing.assert_allclose(distance_factor(depth, 2), [[1.0, 0.25], [0.0, 1 / 16]], rtol=1e-6)
    np.testing.assert_allclose(distance_factor(depth, 0.5), [[1.0, 2**-0.5], [0.0, 0.5]], rtol=1e-6)
    for bad in ("lidar", True, -1):
        with pytest.raises(ConfigError, match="distance must be 'kinect' or a finite number > 0"):
            distance_factor(depth, bad)


def test_kinect_distance_factor_uses_the_smallest_noise_of_the_frame():
    # Below 0.4 m the Kinect noise model rises again: the best pixel is the one nearest 0.4 m.
    depth = np.array([[0.2, 0.45, 1.0]], dtype=np.float32)
    factor = distance_factor(depth, "kinect")
    sigma = kinect_axial_sigma(depth.astype(np.float64))
    np.testing.assert_allclose(factor, sigma[0, 1] / sigma, rtol=1e-6)
    assert factor.max() == pytest.approx(1.0) and (factor <= 1).all()


# ----------------------------------------------------------------------------- discontinuities
def edges_reference(depth, threshold):
    h, w = depth.shape
    out = np.zeros((h, w), dtype=bool)
    for r in range(h):
        for c in range(w):
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if (dr or dc) and 0 <= rr < h and 0 <= cc < w and depth[r, c] > 0 and depth[rr, cc] > 0:
                        if abs(depth[r, c] - depth[rr, cc]) > threshold * min(depth[r, c], depth[rr, cc]):
                            out[r, c] = True
    return out


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), threshold=st.floats(0.01, 0.5))
def test_depth_edges_against_brute_force(seed, threshold):
    rng = np.random.default_rng(seed)
    # 3.0 / 3.05 / 3.2: relative jumps whose verdict depends on scaling by the depth (> 1 m)
    depth = rng.choice([0.0, 1.0, 1.02, 1.5, 3.0, 3.05, 3.2], size=(7, 9)).astype(np.float64)
    np.testing.assert_array_equal(depth_edges(depth, threshold), edges_reference(depth, threshold))


def test_step_edges_and_holes():
    depth = np.ones((4, 6), dtype=np.float32)
    depth[:, 3:] = 2.0
    expected = np.zeros((4, 6), dtype=bool)
    expected[:, 2:4] = True
    np.testing.assert_array_equal(depth_edges(depth, 0.05), expected)
    assert not depth_edges(depth, 1.5).any()  # a jump of 1 m at 1 m is 100 %
    # the default threshold is a 5 % jump
    np.testing.assert_array_equal(depth_edges(np.array([[1.0, 1.06]])), [[True, True]])
    assert not depth_edges(np.array([[1.0, 1.04]])).any()
    with pytest.raises(ConfigError, match="edge_threshold"):
        depth_edges(depth, 0)
    holes = np.ones((4, 6), dtype=np.float32)
    holes[:, 3:] = 0.0
    assert not depth_edges(holes).any()


def test_discontinuity_factor_formula():
    depth = np.ones((5, 9), dtype=np.float32)
    depth[:, 5:] = 3.0
    width = 1.5
    edges = edges_reference(depth, 0.05)
    edge_pixels = np.argwhere(edges)
    expected = np.empty(depth.shape)
    for r in range(depth.shape[0]):
        for c in range(depth.shape[1]):
            d = min(math.hypot(r - er, c - ec) for er, ec in edge_pixels)
            expected[r, c] = 1 - math.exp(-(d**2) / (2 * width**2))
    np.testing.assert_allclose(discontinuity_factor(depth, width), expected, atol=1e-6)
    flat = discontinuity_factor(np.ones((3, 3)), 2.0)
    assert flat.shape == (3, 3) and (flat == 1).all()
    # 1.5 m next to 2.5 m is a 67 % jump: no edge at a 70 % threshold
    np.testing.assert_array_equal(discontinuity_factor(depth / 2 + 1, width, threshold=0.7), np.ones((5, 9)))
    with pytest.raises(ConfigError, match="edges width"):
        discontinuity_factor(depth, 0)


# ----------------------------------------------------------------------------- semantics
def test_semantic_table_lookup_and_default():
    labels = np.array([[1, 2], [2, 7]])
    np.testing.assert_allclose(
        semantic_factor(labels, {"1": 0.9, "2": 0.5, "default": 0.1}), [[0.9, 0.5], [0.5, 0.1]]
    )
    with pytest.raises(ConfigError, match="7"):
        semantic_factor(labels, {1: 0.9, 2: 0.5})
    with pytest.raises(ConfigError, match=r"\[0, 1\]"):
        semantic_factor(labels, {1: 1.5, 2: 0.5, 7: 0})
    with pytest.raises(ConfigError, match="integer class id"):
        semantic_factor(labels, {"wall": 0.5})
    with pytest.raises(ConfigError, match="integer"):
        semantic_factor(labels.astype(float), {1: 0.5})


def test_semantic_table_checks_every_value():
    for values, default in (
        ({1: 0.5}, 1.5),
        ({1: None}, None),
        ({1: True}, None),
        ({1: "0.5"}, None),
        ({1: -0.1}, None),
    ):
        with pytest.raises(ConfigError, match=r"\[0, 1\]"):
            SemanticTable(values, default)
    table = SemanticTable({1: 0, 2: 1}, default=0.0)  # the ends of [0, 1] are allowed
    np.testing.assert_array_equal(table.lookup(np.array([[1, 2], [3, 1]])), [[0.0, 1.0], [0.0, 0.0]])
    looked_up = SemanticTable({1: 0, 2: 1}).lookup(np.array([[1, 2], [2, 1]]))
    assert looked_up.dtype == np.float64 and looked_up.shape == (2, 2)
    # "default" may come first in a mapping
    assert load_semantic_table({"default": 0.5, "3": 0.25}).values == {3: 0.25}


def test_missing_class_ids_are_listed_up_to_ten():
    table = SemanticTable({0: 1.0}, source="mine")
    with pytest.raises(
        ConfigError, match=r"mine has no reliability for class ids 1, 2, 3, 4, 5, 6, 7, 8, 9, 10 \.\.\.;"
    ):
        table.lookup(np.arange(13))
    with pytest.raises(ConfigError, match=r"class ids 1, 2, 3, 4, 5, 6, 7, 8, 9, 10;"):
        table.lookup(np.arange(11))
    with pytest.raises(ConfigError, match=r"class ids 1, 2, 3, 4, 5, 6, 7, 8, 9, 10 \.\.\.;"):
        table.lookup(np.arange(12))  # 11 missing: the eleventh is left out
    with pytest.raises(ConfigError, match="nyu40 has no reliability for class ids 41"):
        semantic_factor(np.array([[41]]), "nyu40")


def test_semantic_table_from_json_file(tmp_path):
    path = tmp_path / "table.json"
    path.write_text(json.dumps({"3": 0.25, "4": 1.0, "default": 0.5}))
    table = load_semantic_table(str(path))
    assert dict(table.values) == {3: 0.25, 4: 1.0} and table.default == 0.5
    np.testing.assert_allclose(semantic_factor(np.array([[3, 4, 9]]), str(path)), [[0.25, 1.0, 0.5]])
    with pytest.raises(ConfigError, match="not a file"):
        load_semantic_table(str(tmp_path / "missing.json"))
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(ConfigError, match="cannot read"):
        load_semantic_table(str(broken))
    # a wrong value names the file it came from
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"3": 2.0}))
    with pytest.raises(ConfigError, match=f"semantic table '{bad}'"):
        load_semantic_table(str(bad))


def test_shipped_nyu40_table():
    names = nyu40_class_names()
    assert sorted(names) == list(range(1, 41))
    assert (names[1], names[2], names[19], names[22], names[40]) == (
        "wall",
        "floor",
        "mirror",
        "ceiling",
        "otherprop",
    )
    table = load_semantic_table("nyu40")
    assert sorted(table.values) == list(range(0, 41)) and table.default is None
    assert all(0 <= v <= 1 for v in table.values.values())
    # id → name → value, for a few classes of the shipped prior (docstring of reliability_terms)
    shipped = {0: 0.7, 1: 0.95, 2: 0.9, 9: 0.2, 19: 0.1, 22: 0.85, 25: 0.3}
    assert {i: table.values[i] for i in shipped} == shipped
    np.testing.assert_allclose(
        semantic_factor(np.array([[1, 19], [9, 22]]), "nyu40"), [[0.95, 0.1], [0.2, 0.85]]
    )


def test_table_from_class_names_maps_other_ids_through_nyu40_names():
    table = table_from_class_names({101: "wall", 205: "mirror"}, default=0.3)
    assert dict(table.values) == {101: 0.95, 205: 0.1} and table.default == 0.3
    np.testing.assert_allclose(semantic_factor(np.array([[101, 205, 7]]), table), [[0.95, 0.1, 0.3]])
    own = table_from_class_names({4: "wall"}, name_table={"wall": 0.4})
    assert dict(own.values) == {4: 0.4} and own.default is None
    with pytest.raises(ConfigError, match="class names"):
        table_from_class_names({5: "spaceship"})


# ----------------------------------------------------------------------------- wiring
def test_reliability_default_is_exactly_the_paper_score():
    depth, intr = wavy_scene()
    normals = estimate_normals(depth, intr)
    np.testing.assert_array_equal(reliability(depth, intr), angle_score(normals, DEFAULT_BETA))
    np.testing.assert_array_equal(reliability(depth, intr, beta=3.5), angle_score(normals, 3.5))
    assert not ReliabilityTerms().active


def test_reliability_terms_multiply():
    depth, intr = wavy_scene()
    normals = estimate_normals(depth, intr)
    labels = np.where(np.arange(depth.shape[1]) < 10, 1, 2)[None, :].repeat(depth.shape[0], 0)
    table = {1: 0.9, 2: 0.4}
    combined = reliability(
        depth, intr, beta=2, curvature=2, distance="kinect", edges=2.0, semantic=table, labels=labels
    )
    expected = (
        angle_score(normals, 2)
        * curvature_factor(normals.curvature, 2)
        * distance_factor(depth, "kinect")
        * discontinuity_factor(depth, 2.0)
        * semantic_factor(labels, table)
    )
    np.testing.assert_allclose(combined, expected, rtol=1e-6)
    assert combined.dtype == np.float32 and 0 <= combined.min() and combined.max() <= 1
    only_distance = reliability(normals, distance=2)
    np.testing.assert_allclose(only_distance, angle_score(normals) * distance_factor(depth, 2), rtol=1e-6)
    strict_edges = reliability(normals, edges=2.0, edge_threshold=0.3)
    assert not np.array_equal(discontinuity_factor(depth, 2.0, 0.3), discontinuity_factor(depth, 2.0))
    np.testing.assert_allclose(
        strict_edges, angle_score(normals) * discontinuity_factor(depth, 2.0, 0.3), rtol=1e-6
    )
    for terms in (ReliabilityTerms(), ReliabilityTerms(curvature=1.0), ReliabilityTerms(distance="kinect")):
        assert terms.factor(normals).dtype == np.float32 and terms.factor(normals).shape == depth.shape


def test_semantic_term_needs_matching_labels():
    depth, intr = wavy_scene()
    with pytest.raises(ConfigError, match="label map"):
        reliability(depth, intr, semantic="nyu40")
    with pytest.raises(ShapeMismatchError):
        reliability(depth, intr, semantic="nyu40", labels=np.ones((3, 3), dtype=int))


def test_geometry_sampler_default_is_unchanged_and_takes_terms():
    depth, intr = wavy_scene()
    normals = estimate_normals(depth, intr)
    # with the normals given the draws come from the urn over the whole map, index for index
    plain = sample(depth, 20, sampler="geometry", intrinsics=intr, normals=normals, seed=5)
    score = angle_score(normals, DEFAULT_BETA)
    reference = weighted_without_replacement(score.ravel(), 20, np.random.default_rng(5))
    np.testing.assert_array_equal(plain.rows * depth.shape[1] + plain.cols, reference)
    np.testing.assert_array_equal(plain.weights, score)
    np.testing.assert_array_equal(
        sample(depth, 20, sampler="geometry", intrinsics=intr, seed=5).weights, score
    )

    labels = np.full(depth.shape, 22)
    labels[:, :5] = 9
    spec = "geometry:curvature=1,distance=kinect,edges=2,semantic=nyu40"
    termed = sample(depth, 20, sampler=spec, intrinsics=intr, seed=5, labels=labels)
    expected = reliability(
        depth, intr, curvature=1, distance="kinect", edges=2, semantic="nyu40", labels=labels
    )
    np.testing.assert_array_equal(termed.weights, expected)
    assert (termed.weights[termed.rows, termed.cols] > 0).all()
    with pytest.raises(ConfigError, match="unknown option curvy for sampler 'geometry'; options are beta, "):
        sample(depth, 20, sampler="geometry:curvy=1", intrinsics=intr, seed=5)


def test_terms_reach_the_weighted_spatial_samplers():
    depth, intr = wavy_scene(seed=1)
    expected = reliability(depth, intr, distance=2)
    for spec in (
        "stratified:weight=geometry,distance=2",
        "poisson-disk:weight=geometry,distance=2",
        "mixture:lam=1,distance=2",
    ):
        result = sample(depth, 10, sampler=spec, intrinsics=intr, seed=0)
        scale = 1.0 if not spec.startswith("mixture") else float(expected.sum())
        np.testing.assert_allclose(result.weights * scale, expected, rtol=1e-5, atol=1e-7)
