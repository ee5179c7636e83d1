"""Regenerate the sampler pictures of the README from the real frames in ../shared/data/rgbd.

python scripts/readme_figures.py [--out docs/images]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import geosparse as gs
from geosparse.io import load_depth, load_rgb
from geosparse.samplers import DEFAULT_SAMPLER
from geosparse.viz import save_sampler_comparison_png

RGBD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"
FRAMES = {"tum": (5000.0, "tum", "color.png"), "nyu_raw": (1000.0, "nyu-depth", "color.png")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/images")
    parser.add_argument("-k", type=int, default=500)
    args = parser.parse_args()
    for name, (scale, intr_name, colour) in FRAMES.items():
        folder = RGBD / name
        depth = load_depth(folder / "depth.png", scale)
        rgb = load_rgb(folder / colour)
        intr = gs.Intrinsics.preset(intr_name)
        normals = gs.estimate_normals(depth, intr)
        samplers = {
            "uniform": "uniform",
            "geometry (the paper)": "geometry",
            "weighted poisson-disk (recommended)": DEFAULT_SAMPLER,
        }
        samples = {
            label: gs.sample(depth, args.k, sampler=spec, intrinsics=intr, normals=normals, seed=0)
            for label, spec in samplers.items()
        }
        out = Path(args.out) / f"samplers_{name}.png"
        save_sampler_comparison_png(
            out,
            rgb,
            gs.reliability(normals),
            samples,
            f"{name}: reliability and K = {args.k} points of each sampler",
        )
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
