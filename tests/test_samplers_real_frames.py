"""The extra samplers on a real Kinect frame (skipped when ../shared/data is absent)."""

from __future__ import annotations

import numpy as np
import pytest

from geosparse import Intrinsics, estimate_normals, sample
from geosparse.evaluation.metrics import coverage_distance
from geosparse.io import load_depth, load_rgb
from geosparse.samplers.spatial import poisson_disk_radius_bound

from .conftest import REAL_FRAMES, colour_file, real_frame_dir


@pytest.fixture(scope="module")
def tum_frame():
    folder = real_frame_dir("tum")
    scale, preset = REAL_FRAMES["tum"]
    depth = load_depth(folder / "depth.png", scale)
    intr = Intrinsics.preset(preset)
    return depth, load_rgb(colour_file(folder)), intr, estimate_normals(depth, intr)


@pytest.mark.parametrize(
    "spec",
    [
        "stratified",
        "stratified:weight=geometry,pick=max",
        "poisson-disk",
        "poisson-disk:weight=geometry",
        "stereo",
        "mixture",
        "geometry:curvature=2,distance=kinect,edges=3",
    ],
)
def test_exact_k_valid_pixels_on_a_real_frame(tum_frame, spec):
    depth, rgb, intr, normals = tum_frame
    result = sample(depth, 300, sampler=spec, intrinsics=intr, rgb=rgb, normals=normals, seed=0)
    assert result.k == 300 and np.unique(result.rows * depth.shape[1] + result.cols).size == 300
    assert (depth[result.rows, result.cols] > 0).all()


def test_spread_samplers_cover_the_frame_better_than_uniform(tum_frame):
    depth, rgb, intr, normals = tum_frame
    valid = depth > 0

    def coverage(spec):
        draws = [sample(depth, 200, sampler=spec, intrinsics=intr, normals=normals, seed=s) for s in range(3)]
        return np.mean([coverage_distance(valid, r.rows, r.cols) for r in draws])

    uniform, stratified, blue = coverage("uniform"), coverage("stratified"), coverage("poisson-disk")
    assert blue < stratified < uniform
    result = sample(depth, 200, sampler="poisson-disk", seed=1)
    points = np.stack([result.rows, result.cols], axis=1).astype(float)
    gaps = np.sqrt(((points[:, None] - points[None]) ** 2).sum(-1)) + np.eye(200) * 1e9
    assert gaps.min() >= poisson_disk_radius_bound(int(valid.sum()), 200)
