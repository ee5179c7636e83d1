"""The ``lidar`` sampler against closed-form geometry: the rays of a rotating multi-beam LiDAR
traced by hand onto planes, with and without an offset and a pitch, range limits, occlusion by a
nearer panel; its randomness, drop-out and errors like every sampler's."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import geosparse as gs
from geosparse.cli import main
from geosparse.cli.evaluate import split_specs
from geosparse.errors import ConfigError, NotEnoughPixelsError
from geosparse.geometry import reliability
from geosparse.samplers import check_sampler_spec
from geosparse.samplers.lidar_scan import LidarRig, scan

H, W = 160, 320
INTR = gs.Intrinsics(240.0, 236.0, 161.3, 70.6, W, H)


def ray_directions(rig: LidarRig, phase: float, span: float = 80.0):
    """(N, 3) unit ray directions in the camera frame, with their beam index, for the azimuths
    phase + j·step within ±span degrees, traced from the rig's definition."""
    elevations = np.radians(np.linspace(rig.vfov[0], rig.vfov[1], rig.beams))
    steps = np.arange(-math.ceil(span / rig.azimuth_step), math.ceil(span / rig.azimuth_step) + 1)
    azimuths = np.radians(phase + steps * rig.azimuth_step)
    phi, theta = np.meshgrid(elevations, azimuths, indexing="ij")
    beam = np.broadcast_to(np.arange(rig.beams)[:, None], phi.shape)
    # the LiDAR's level frame: x right, y down, z forward; elevation up, azimuth to the right
    level = np.stack([np.cos(phi) * np.sin(theta), -np.sin(phi), np.cos(phi) * np.cos(theta)], -1)
    p = math.radians(rig.pitch)
    rotation = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
    return (level.reshape(-1, 3) @ rotation), beam.ravel()  # R⁻¹ = Rᵀ: row vectors times R


def project(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return INTR.fx * points[:, 0] / points[:, 2] + INTR.cx, INTR.fy * points[:, 1] / points[:, 2] + INTR.cy


def expected_pixels(u, v, keep, tolerance: float = 1e-3):
    """(certain, ambiguous) sets of flat pixels hit by the rays whose projection is (u, v): a
    ray within ``tolerance`` of a pixel boundary may land on either side."""
    inside = keep & (u > -0.5) & (u < W - 0.5) & (v > -0.5) & (v < H - 0.5)
    u, v = u[inside], v[inside]
    col, row = np.floor(u + 0.5).astype(int), np.floor(v + 0.5).astype(int)
    near_edge = (np.abs((u + 0.5) % 1 - 0.5) > 0.5 - tolerance) | (
        np.abs((v + 0.5) % 1 - 0.5) > 0.5 - tolerance
    )
    flat = row * W + col
    return set(flat[~near_edge].tolist()), set(flat[near_edge].tolist())


def assert_hits(drawn, certain, ambiguous):
    drawn = set(np.asarray(drawn).tolist())
    assert certain <= drawn, f"{len(certain - drawn)} rays of {len(certain)} missing"
    assert drawn <= certain | _neighbours(ambiguous), (
        f"{len(drawn - certain - _neighbours(ambiguous))} extra pixels"
    )


def _neighbours(flat: set) -> set:
    out = set()
    for f in flat:
        r, c = divmod(f, W)
        out |= {(r + dr) * W + c + dc for dr in (-1, 0, 1) for dc in (-1, 0, 1)}
    return out


def plane_depth(normal, offset) -> np.ndarray:
    """Depth of the plane n·P = offset seen by the camera (0 where it is behind)."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones_like(u)], -1)
    t = offset / (rays @ np.asarray(normal, dtype=np.float64))
    return np.where(t > 0, t, 0).astype(np.float32)


def test_rings_on_a_plane_follow_the_closed_form_elevation_lines():
    """Co-located with the camera: ray (φ_i, θ_j) lands at u = cx + fx·tan θ,
    v = cy − fy·tan φ_i·√(1 + ((u − cx)/fx)²), on any surface; every drawn pixel is within
    half a pixel of one such point, and every such point in the image is drawn."""
    rig = LidarRig(beams=16, vfov=(-15.0, 5.0), azimuth_step=0.7)
    depth = np.full((H, W), 12.0, np.float32)
    result = scan(depth, INTR, rig, phase=0.23)
    directions, beam = ray_directions(rig, 0.23)
    ahead = directions[:, 2] > 0
    u, _ = project(directions)
    phi = np.radians(rig.elevations())[beam]
    v = INTR.cy - INTR.fy * np.tan(phi) * np.sqrt(1 + ((u - INTR.cx) / INTR.fx) ** 2)
    assert_hits(result.flat, *expected_pixels(u, v, ahead))
    rows, cols = np.divmod(result.flat, W)
    line = INTR.cy - INTR.fy * np.tan(np.radians(rig.elevations())[result.beam]) * np.sqrt(
        1 + ((cols - INTR.cx) / INTR.fx) ** 2
    )
    slope = INTR.fy * np.abs(np.tan(np.radians(rig.elevations())[result.beam])) / INTR.fx  # |dv/du| ≤ this
    assert np.all(np.abs(rows - line) <= 0.5 + 0.5 * slope + 1e-3)
    assert np.unique(result.beam).size == np.unique(beam[ahead & (np.abs(v - 79) < 80)]).size
    # the range of a return is that of its pixel's point, 12 m · |K⁻¹(u, v, 1)|
    xn, yn = (cols - INTR.cx) / INTR.fx, (rows - INTR.cy) / INTR.fy
    np.testing.assert_allclose(result.range, 12.0 * np.sqrt(xn**2 + yn**2 + 1), rtol=1e-6)


@pytest.mark.parametrize(
    ("offset", "pitch", "normal", "plane"),
    [
        ((0.3, -0.5, -0.4), 0.0, (0, 0, 1), 8.0),  # a wall 8 m ahead, the LiDAR above, behind, right
        ((-0.2, -0.1, 0.3), 4.0, (0, 0, 1), 6.0),  # tilted down 4°
        ((0.0, -0.08, -0.27), 0.0, (0.2, 0, 1), 9.0),  # a slanted wall, KITTI's mounting
    ],
)
def test_offset_and_pitch_trace_every_ray_to_its_pixel(offset, pitch, normal, plane):
    rig = LidarRig(beams=12, vfov=(-14.0, 3.0), azimuth_step=0.9, offset=offset, pitch=pitch)
    depth = plane_depth(normal, plane)
    result = scan(depth, INTR, rig, phase=0.4)
    directions, _ = ray_directions(rig, 0.4)
    n, t = np.asarray(normal, float), np.asarray(offset, float)
    s = (plane - n @ t) / (directions @ n)  # the ray t + s·d meets n·P = plane
    hits = t + s[:, None] * directions
    u, v = project(hits)
    assert_hits(result.flat, *expected_pixels(u, v, (s > 0) & (hits[:, 2] > 0)))
    assert result.flat.size > 300
    # the range of a return is that of its pixel's point from the LiDAR's origin
    rows, cols = np.divmod(result.flat, W)
    z = depth[rows, cols].astype(np.float64)
    points = np.stack([(cols - INTR.cx) / INTR.fx * z, (rows - INTR.cy) / INTR.fy * z, z], -1)
    np.testing.assert_allclose(result.range, np.linalg.norm(points - t, axis=1), rtol=1e-6)


def test_range_limits_cut_the_rings_on_the_ground_where_the_closed_form_says():
    """A road 1.65 m below the camera: beam φ < 0 meets it at range h / sin(−φ) straight ahead,
    h / (−d_y) along any ray d; rings beyond max_range or inside min_range are gone."""
    rig = LidarRig(beams=20, vfov=(-24.0, -2.0), azimuth_step=1.0, min_range=5.0, max_range=20.0)
    depth = plane_depth((0, 1, 0), 1.65)
    result = scan(depth, INTR, rig, phase=0.0)
    directions, beam = ray_directions(rig, 0.0)
    s = 1.65 / directions[:, 1]
    u, v = project(s[:, None] * directions)
    # a return's range is its pixel centre's, within 0.5 % of its ray's here: rays that close
    # to a limit may go either way
    certain, ambiguous = expected_pixels(u, v, (s >= 5.0 * 1.005) & (s <= 20.0 / 1.005))
    either, ambiguous_too = expected_pixels(u, v, (s >= 5.0 / 1.005) & (s <= 20.0 * 1.005))
    assert_hits(result.flat, certain, ambiguous | ambiguous_too | (either - certain))
    in_image = (u > -0.5) & (u < W - 0.5) & (v > -0.5) & (v < H - 0.5)
    strict, loose = (s >= 5.0 * 1.005) & (s <= 20.0 / 1.005), (s >= 5.0 / 1.005) & (s <= 20.0 * 1.005)
    rings = set(np.unique(result.beam).tolist())
    assert set(beam[strict & in_image].tolist()) <= rings <= set(beam[loose & in_image].tolist())
    reach = 1.65 / np.sin(-np.radians(rig.elevations()))  # straight ahead
    assert np.all(reach[result.beam] <= 20.0) and np.any(reach > 20.0) and np.any(reach < 5.0)
    assert np.all((result.range >= 5.0) & (result.range <= 20.0))


def test_a_nearer_panel_hides_the_wall_behind_it_from_the_lidar():
    """A 1 m panel 3 m ahead before a wall at 10 m, the LiDAR 0.6 m above the camera: no return
    on the wall where the panel stands between it and the LiDAR (its shadow, traced by hand)."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    xn, yn = (u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy
    on_panel = (np.abs(3 * xn) <= 0.5) & (np.abs(3 * yn) <= 0.5)
    depth = np.where(on_panel, 3.0, 10.0).astype(np.float32)
    origin = np.array([0.0, -0.6, 0.0])
    rig = LidarRig(beams=40, vfov=(-20.0, 10.0), azimuth_step=0.3, offset=tuple(origin))
    result = scan(depth, INTR, rig, phase=0.1)
    rows, cols = np.divmod(result.flat, W)
    # wall points P = 10·(xn, yn, 1); the segment origin → P crosses z = 3 at origin + λ(P − origin)
    wall = np.stack([10 * xn, 10 * yn, np.full_like(xn, 10.0)], -1)
    lam = 3.0 / 10.0
    cross = origin + lam * (wall - origin)
    margin = 0.02  # metres on the panel, ≈ 1.6 px on the wall
    shadow = (np.abs(cross[..., 0]) <= 0.5 - margin) & (np.abs(cross[..., 1]) <= 0.5 - margin)
    lit = (np.abs(cross[..., 0]) > 0.5 + margin) | (np.abs(cross[..., 1]) > 0.5 + margin)
    hit_wall = ~on_panel[rows, cols]
    assert not np.any(shadow[rows[hit_wall], cols[hit_wall]])  # nothing behind the panel
    assert np.count_nonzero(on_panel[rows, cols]) > 50  # the panel itself is scanned
    # elsewhere on the wall every ray lands where it is traced to
    directions, _ = ray_directions(rig, 0.1)
    s = (10.0 - origin[2]) / directions[:, 2]
    pu, pv = project(origin + s[:, None] * directions)
    inside = (pu > -0.5) & (pu < W - 0.5) & (pv > -0.5) & (pv < H - 0.5)
    certain, _ = expected_pixels(pu, pv, inside)
    lit_certain = {f for f in certain if lit.ravel()[f] and not _near_panel(f, on_panel)}
    assert lit_certain <= set(result.flat.tolist()) and len(lit_certain) > 1000


def _near_panel(flat: int, on_panel: np.ndarray) -> bool:
    r, c = divmod(flat, W)
    return bool(on_panel[max(r - 2, 0) : r + 3, max(c - 2, 0) : c + 3].any())


# ----------------------------------------------------------------------------- the sampler
SPEC = "lidar:beams=16,vfov=-15:5,hres=0.7"


def wall():
    return np.full((H, W), 12.0, np.float32)


def test_seeds_phase_k_and_all():
    a = gs.sample(wall(), 200, sampler=SPEC, intrinsics=INTR, seed=5)
    b = gs.sample(wall(), 200, sampler=SPEC, intrinsics=INTR, seed=5)
    np.testing.assert_array_equal(a.rows, b.rows)
    np.testing.assert_array_equal(a.cols, b.cols)
    assert a.k == 200 and a.sampler == "lidar" and a.weights is None
    np.testing.assert_array_equal(a.values, 12.0)
    full = gs.sample(wall(), 1, sampler=SPEC + ",phase=0.3,all=true", intrinsics=INTR, seed=0)
    assert set(full.rows * W + full.cols) == set(scan(wall(), INTR, LidarRig(16, (-15, 5), 0.7), 0.3).flat)
    assert np.all(np.diff(full.rows * W + full.cols) > 0)  # raster order
    sub = gs.sample(wall(), 50, sampler=SPEC + ",phase=0.3", intrinsics=INTR, seed=1)
    assert set(sub.rows * W + sub.cols) <= set(full.rows * W + full.cols)
    # the phase is drawn per seed: two seeds scan different azimuths
    other = gs.sample(wall(), 1, sampler=SPEC + ",all=true", intrinsics=INTR, seed=6)
    again = gs.sample(wall(), 1, sampler=SPEC + ",all=true", intrinsics=INTR, seed=7)
    assert set(other.cols) != set(again.cols)
    n = full.k
    with pytest.raises(NotEnoughPixelsError, match=f"scan has {n}"):
        gs.sample(wall(), n + 1, sampler=SPEC + ",phase=0.3", intrinsics=INTR, seed=0)
    fewer = gs.sample(wall(), n + 1, sampler=SPEC + ",phase=0.3", intrinsics=INTR, seed=0, allow_fewer=True)
    assert fewer.k == n


def test_dropout_and_reliability_weighted_dropout_keep_the_stated_fractions():
    depth = plane_depth((0, 0.8, 1), 6.0)  # a plane seen at varying angles
    base = scan(depth, INTR, LidarRig(16, (-15, 5), 0.7), 0.3).flat
    r = reliability(depth, INTR).ravel()[base].astype(np.float64)
    kept = np.zeros(base.size)
    runs = 400
    for seed in range(runs):
        s = gs.sample(
            depth,
            1,
            sampler=SPEC + ",phase=0.3,all=true,dropout=0.25,weight=geometry",
            intrinsics=INTR,
            seed=seed,
        )
        kept += np.isin(base, s.rows * W + s.cols)
        assert set(s.rows * W + s.cols) <= set(base)
    p = 0.75 * r
    # per point, Binomial(runs, p): the total over all points within 5 standard deviations
    assert abs(kept.sum() - runs * p.sum()) < 5 * math.sqrt(runs * (p * (1 - p)).sum())
    low, high = r < np.median(r), r >= np.median(r)
    for part in (low, high):
        assert abs(kept[part].sum() - runs * p[part].sum()) < 5 * math.sqrt(runs * (p * (1 - p))[part].sum())


def test_errors():
    with pytest.raises(ConfigError, match="needs intrinsics"):
        gs.sample(wall(), 5, sampler=SPEC, seed=0)
    with pytest.raises(ConfigError, match="option vfov of sampler 'lidar' must be a LOW:HIGH"):
        check_sampler_spec("lidar:vfov=-24.9")
    with pytest.raises(ConfigError, match="option offset of sampler 'lidar' must be a X:Y:Z"):
        check_sampler_spec("lidar:offset=0:1")
    with pytest.raises(ConfigError, match="LOW < HIGH for more than one beam"):
        gs.sample(wall(), 5, sampler="lidar:vfov=3:3", intrinsics=INTR, seed=0)
    with pytest.raises(ConfigError, match="for weight=geometry"):
        gs.sample(wall(), 5, sampler=SPEC + ",beta=2", intrinsics=INTR, seed=0)
    with pytest.raises(ConfigError, match="coarser azimuth step"):
        gs.sample(wall(), 5, sampler="lidar:beams=128,hres=0.0001", intrinsics=INTR, seed=0)
    with pytest.raises(NotEnoughPixelsError, match="hits no pixel"):
        gs.sample(wall(), 5, sampler="lidar:vfov=40:60,beams=4", intrinsics=INTR, seed=0)
    with pytest.raises(ConfigError, match="unknown option"):
        check_sampler_spec("lidar:rings=3")


def test_evaluate_keeps_a_spec_with_colons_in_its_values_whole():
    assert split_specs(
        ["uniform,lidar:beams=64,vfov=-24.9:2.0,hres=0.2,offset=0:-0.08:-0.27;geometry:beta=2"]
    ) == [
        "uniform",
        "lidar:beams=64,vfov=-24.9:2.0,hres=0.2,offset=0:-0.08:-0.27",
        "geometry:beta=2",
    ]


def test_cli_sample_lidar(tmp_path, capsys):
    np.save(tmp_path / "d.npy", wall())
    code = main(
        [
            "sample",
            "--depth",
            str(tmp_path / "d.npy"),
            "--intrinsics",
            "240,236,161.3,70.6",
            "-k",
            "30",
            "--sampler",
            SPEC,
            "--seed",
            "0",
            "--out",
            str(tmp_path / "s.npy"),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0, err
    assert np.count_nonzero(np.load(tmp_path / "s.npy")) == 30


def test_evaluate_records_every_return_of_the_scan(tmp_path):
    """``evaluate`` with ``lidar:all=true``: each record's k_drawn is the scan's count on its frame."""
    spec = "lidar:beams=32,vfov=-20:10,hres=0.5,phase=0.1,all=true"
    out = tmp_path / "out"
    argv = ["evaluate", "--dataset", "synthetic", "--frames", "2", "--dataset-option", "width=160"]
    argv += ["--dataset-option", "height=120", "--samplers", spec, "--k", "100", "--seeds", "0"]
    argv += ["--backend", "nearest", "--no-progress", "--no-plots", "--out", str(out)]
    assert main(argv) == 0
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    dataset = gs.datasets.open_dataset("synthetic", frames=2, width=160, height=120)
    rig = LidarRig(beams=32, vfov=(-20.0, 10.0), azimuth_step=0.5)
    for record, frame in zip(sorted(records, key=lambda r: r["frame"]), sorted(dataset, key=lambda f: f.id)):
        assert record["frame"] == frame.id and record["status"] == "ok"
        assert record["k_drawn"] == scan(frame.depth, frame.intrinsics, rig, 0.1).flat.size > 100
