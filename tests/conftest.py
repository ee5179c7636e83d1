"""Shared fixtures: the real frames beside the project and analytic scenes with known normals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from geosparse import Intrinsics

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
RGBD = SHARED / "data" / "rgbd"

#: The real frames of ../shared/data/rgbd: folder, depth scale (units per metre), intrinsics.
REAL_FRAMES = {
    "nyu_raw": (1000.0, "nyu-depth"),
    "tum": (5000.0, "tum"),
    "sun": (1000.0, "primesense"),
}


def real_frame_dir(name: str) -> Path:
    folder = RGBD / name
    if not (folder / "depth.png").is_file():
        pytest.skip(
            f"real RGB-D frame {folder} is absent (it lives in ../shared/data/rgbd beside the project)"
        )
    return folder


def colour_file(folder: Path) -> Path:
    return next(p for p in (folder / "color.png", folder / "color.jpg") if p.is_file())


def small_intrinsics(width: int = 64, height: int = 48, f: float = 60.0) -> Intrinsics:
    return Intrinsics(f, f * 1.02, (width - 1) / 2 + 0.3, (height - 1) / 2 - 0.2, width, height)


def rays(intr: Intrinsics, height: int, width: int) -> np.ndarray:
    """(H, W, 3) float64 viewing rays (xn, yn, 1) of every pixel."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], axis=2)


def render_plane(intr, height, width, normal, offset):
    """Depth of the plane nᵀp = offset (n facing the camera, offset < 0) and its unit normal."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    r = rays(intr, height, width)
    t = offset / (r @ n)
    depth = np.where(t > 0, t, 0.0).astype(np.float32)
    return depth, np.broadcast_to(n, (height, width, 3))


def render_sphere(intr, height, width, centre, radius, background=6.0):
    """Depth of a sphere before a fronto-parallel wall; true normals (facing the camera)."""
    c = np.asarray(centre, dtype=np.float64)
    r = rays(intr, height, width)
    a = (r * r).sum(2)
    b = -2 * (r @ c)
    cc = c @ c - radius**2
    disc = b * b - 4 * a * cc
    hit = disc > 0
    t = np.where(hit, (-b - np.sqrt(np.where(hit, disc, 0))) / (2 * a), background)
    normals = np.where(hit[..., None], r * t[..., None] - c, np.array([0.0, 0.0, -1.0]))
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    return t.astype(np.float32), normals, hit


def render_box_corner(intr, height, width, corner=(0.0, 0.0, 2.0)):
    """Depth of a room corner: three orthogonal planes seen from inside, rotated off-axis.

    Returns depth, true normals and the index (0, 1, 2) of the plane seen at each pixel.
    """
    angle_y, angle_x = np.radians(35.0), np.radians(-25.0)
    ry = np.array([[np.cos(angle_y), 0, np.sin(angle_y)], [0, 1, 0], [-np.sin(angle_y), 0, np.cos(angle_y)]])
    rx = np.array([[1, 0, 0], [0, np.cos(angle_x), -np.sin(angle_x)], [0, np.sin(angle_x), np.cos(angle_x)]])
    axes = (rx @ ry).T  # rows: the three plane normals, pointing back toward the camera side
    c = np.asarray(corner, dtype=np.float64)
    r = rays(intr, height, width)
    ts = []
    for n in axes:
        n = n if n @ c > 0 else -n
        ts.append((c @ n) / (r @ n))
    ts = np.stack(ts, axis=2)
    ts = np.where(ts > 0, ts, np.inf)
    # the camera is inside the convex octant: a ray leaves it through the nearest plane
    which = np.argmin(ts, axis=2)
    depth = np.take_along_axis(ts, which[..., None], 2)[..., 0]
    normals = np.stack([a if a @ c > 0 else -a for a in axes])[which]
    normals = -normals  # face the camera: nᵀp < 0
    return depth.astype(np.float32), normals, which


@pytest.fixture
def intr_small():
    return small_intrinsics()
