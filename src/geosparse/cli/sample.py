"""``geosparse sample``: draw K sparse depth pixels from one depth map.

Samplers (``--sampler NAME:key=value,...``):

- ``geometry`` (the paper): draws ∝ cos^β θ. Options beta, window, radius, min_points, and
  the reliability terms, all off by default: curvature=γ ((1 − 3κ)^γ), distance=kinect or
  distance=p ((z_min/z)^p), edges=w (pixels from depth edges), edge_threshold (relative jump,
  0.05), semantic=nyu40 or semantic=TABLE.json (needs --labels).
- ``uniform``: K valid pixels, every subset equally likely.
- ``bernoulli``: each valid pixel kept with probability K/N (about K pixels, not exactly).
- ``stratified``: one pixel per cell of a ≈K-cell grid; weight=geometry draws ∝ reliability in
  a cell, pick=max takes its most reliable pixel.
- ``poisson-disk``: blue noise, all pairs ≥ r pixels apart (largest r that gives K, or
  min_distance=r); weight=geometry visits reliable pixels first.
- ``stereo``: the K valid pixels of strongest image gradient (needs --rgb); blur=σ.
- ``mixture``: draws ∝ (1 − lam)/N + lam·r/Σr, lam ∈ [0, 1] (0 = uniform, 1 = geometry).

Samplers with weight=geometry, and mixture, take the geometry options and terms too.
"""

from __future__ import annotations

import argparse

from ..io import load_labels, save_depth
from ..sampling import RECOMMENDED_SAMPLER, available_samplers, sample
from .common import (
    add_depth_arguments,
    add_normal_arguments,
    as_background,
    check_output_suffix,
    load_frame,
    normal_options,
)


def add_parser(subparsers, summary: str) -> None:
    p = subparsers.add_parser("sample", help=summary, description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_depth_arguments(p)
    p.add_argument("-k", "--k", type=int, required=True, help="number of pixels to draw")
    p.add_argument("--sampler", default=RECOMMENDED_SAMPLER,
                   help=f"sampler name with options (default {RECOMMENDED_SAMPLER}, the best in the sampler "
                   "study; 'geometry' is the paper's method), e.g. geometry:beta=4, stratified:weight=geometry, "
                   "poisson-disk, mixture:lam=0.5, geometry:curvature=2,distance=kinect,edges=3 "
                   f"(one of {', '.join(available_samplers())}; see the description above)")
    p.add_argument("--labels", help="(H, W) integer class-id map, .npy or single-channel .png, "
                   "for the semantic reliability term (e.g. --sampler geometry:semantic=nyu40)")
    add_normal_arguments(p)
    p.add_argument("--seed", type=int, default=None, help="random seed (same seed, same pixels)")
    p.add_argument("--allow-fewer", action="store_true", help="take all drawable pixels if fewer than K")
    p.add_argument("--out", required=True, help="sparse depth output, .npy (metres) or .png (16-bit, --depth-scale units)")
    p.add_argument("--reliability-out", help="PNG of the sampler's per-pixel weights (geometric samplers)")
    p.add_argument("--preview", help="PNG of the RGB (or depth) with the sampled points")
    p.set_defaults(func=run)


def run(args) -> int:
    check_output_suffix(args.out, (".npy", ".png"), "--out")
    for option in ("reliability_out", "preview"):
        if getattr(args, option):
            check_output_suffix(getattr(args, option), (".png",), f"--{option.replace('_', '-')}")
    depth, rgb, intrinsics = load_frame(args)
    labels = load_labels(args.labels) if args.labels else None
    result = sample(
        depth, args.k, sampler=args.sampler, intrinsics=intrinsics, seed=args.seed, rgb=rgb,
        labels=labels, allow_fewer=args.allow_fewer, **normal_options(args),
    )
    save_depth(args.out, result.depth, scale=args.depth_scale or 1000.0)
    if args.reliability_out or args.preview:
        from ..viz import save_preview_png, save_reliability_png  # matplotlib, only for pictures
    if args.reliability_out:
        if result.weights is None:
            print(f"note: sampler {result.sampler!r} uses no weights; no reliability image written")
        else:
            save_reliability_png(args.reliability_out, result.weights, f"{result.sampler} weights")
    if args.preview:
        save_preview_png(args.preview, as_background(depth, rgb), result.rows, result.cols,
                         f"{result.sampler}: {result.k} samples")
    print(f"wrote {result.k} samples ({result.sampler}) to {args.out}")
    return 0
