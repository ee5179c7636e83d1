"""The ``lidar`` sampler on a synthetic street seen by KITTI's camera: how dense is its scan?

The frame is KITTI depth completion's 1216×352 crop of the left colour camera (fx = fy =
721.5377, the 2011_09_26 calibration with the crop's principal point), 1.65 m above a road
between two façades 6 m left and 7 m right, three parked cars and a wall 80 m ahead; above
the façades is sky (no depth). Depth is traced exactly per pixel (axis-aligned boxes). The
LiDAR is the HDL-64E of KITTI: 64 beams over −24.9…+2.0°, mounted 0.27 m behind, 0.08 m above
and 0.06 m to the right of the camera (``offset=0.06:-0.08:-0.27``), at several azimuth steps.
For each it prints the share of the crop's pixels that get a point, to set beside the real
``velodyne_raw`` maps (about 5 % of the crop's pixels; docs/sampling.md).

    python scripts/lidar_density.py [--figure docs/images/lidar_street.png]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from geosparse import Intrinsics, sample
from geosparse.samplers.lidar import rig_from_options
from geosparse.samplers.lidar_scan import scan

KITTI_CROP = Intrinsics(721.5377, 721.5377, 609.5593 - 13, 172.854 - 23, 1216, 352)
CAMERA_HEIGHT = 1.65
OFFSET = "0.06:-0.08:-0.27"
#: Axis-aligned boxes (x0, x1, y0, y1, z0, z1) in metres, camera frame (y down).
STREET = [
    (-6.0, 7.0, CAMERA_HEIGHT, CAMERA_HEIGHT + 0.1, 0.0, 80.0),  # road
    (-6.5, -6.0, -10.0, CAMERA_HEIGHT, 0.0, 80.0),  # left façade
    (7.0, 7.5, -10.0, CAMERA_HEIGHT, 0.0, 80.0),  # right façade
    (-6.0, 7.0, -10.0, CAMERA_HEIGHT, 80.0, 80.5),  # the wall at the end
    (-5.2, -3.4, 0.15, CAMERA_HEIGHT, 8.0, 12.2),  # parked car, left
    (3.6, 5.4, 0.2, CAMERA_HEIGHT, 15.0, 19.5),  # parked car, right
    (-0.9, 0.9, 0.25, CAMERA_HEIGHT, 25.0, 29.5),  # car ahead
]


def street_depth(intrinsics: Intrinsics = KITTI_CROP) -> np.ndarray:
    """(H, W) float32 metres of the street, 0 = sky: the nearest box along each pixel's ray."""
    h, w = intrinsics.height, intrinsics.width
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    rays = np.stack(
        [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones_like(u)]
    )
    depth = np.full((h, w), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for box in STREET:
            low, high = np.array(box[0::2])[:, None, None], np.array(box[1::2])[:, None, None]
            t0, t1 = low / rays, high / rays  # the ray is t·(x, y, 1): t is the depth
            near = np.nanmax(np.minimum(t0, t1), axis=0)
            far = np.nanmin(np.maximum(t0, t1), axis=0)
            hit = (near <= far) & (near > 0)
            depth = np.where(hit & (near < depth), near, depth)
    return np.where(np.isfinite(depth), depth, 0).astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", default="0.17,0.09,0.08", help="azimuth steps (degrees) to scan with")
    parser.add_argument("--figure", help="PNG with the depth and the points of the first step")
    args = parser.parse_args()
    depth = street_depth()
    pixels = depth.size
    covered = np.count_nonzero(depth) / pixels
    print(f"synthetic street, {depth.shape[1]}x{depth.shape[0]}: {covered:.1%} with depth")
    print("| azimuth step (°) | points | of the crop's pixels | of those with depth | seconds |")
    print("|---|---|---|---|---|")
    for step in (float(s) for s in args.steps.split(",")):
        rig = rig_from_options(hres=step, offset=OFFSET)
        start = time.perf_counter()
        n = scan(depth, KITTI_CROP, rig, phase=0.0).flat.size
        seconds = time.perf_counter() - start
        print(f"| {step:g} | {n} | {n / pixels:.1%} | {n / np.count_nonzero(depth):.1%} | {seconds:.2f} |")
    if args.figure:
        save_figure_of(depth, float(args.steps.split(",")[0]), args.figure)


def save_figure_of(depth: np.ndarray, step: float, path: str) -> None:
    from geosparse.viz import new_figure, save_figure, show_depth

    drawn = sample(
        depth, 1, sampler=f"lidar:hres={step:g},offset={OFFSET},phase=0,all=true", intrinsics=KITTI_CROP
    )
    fig = new_figure(16.0, 10.5)
    show_depth(fig.add_subplot(2, 1, 1), depth, "synthetic street, KITTI's camera: depth [m]", 0, 80)
    points = np.zeros_like(depth)
    points[drawn.rows, drawn.cols] = depth[drawn.rows, drawn.cols]
    show_depth(fig.add_subplot(2, 1, 2), points, f"lidar:hres={step:g}: {drawn.k} points", 0, 80)
    save_figure(fig, path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
