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
- ``active``: K points in rounds (rounds=4): a reliability-weighted Poisson-disk draw, then
  where the completion backend (backend=learned, or an ensemble backend=linear+nearest whose
  disagreement counts) is least sure × reliability, spacing=px apart; needs --rgb; costs
  rounds − 1 completions.
- ``lidar``: the returns of a rotating multi-beam LiDAR's scan (beams=64, vfov=-24.9:2.0,
  hres=0.17 degrees, min_range, max_range, offset=X:Y:Z metres, pitch, phase, dropout,
  weight=geometry: drop-out ∝ 1 − reliability); K of them, all=true: every one.
- ``given``: K of the points of --given FILE (a dataset's own sparse depth), uniformly, with
  their depth values; K = their number gives exactly them. all=true: all of them, K unused.

Samplers with weight=geometry, and mixture, take the geometry options and terms too.
"""

from __future__ import annotations

import argparse

from ..errors import ConfigError
from ..io import load_depth, load_labels, save_depth
from ..limits import MAX_COUNT
from ..options import parse_spec
from ..samplers import DEFAULT_SAMPLER, SAMPLERS, sample
from .common import (
    DEPTH_SUFFIXES,
    PNG,
    add_depth_arguments,
    add_normal_arguments,
    as_background,
    command_outputs,
    count,
    depth_scale_for,
    load_frame,
    normal_options,
    output_scale,
    plausible_range,
    seed,
)
from .preflight import Problems, check_input_file, check_sampler_specs
from .vocabulary import add_single_flag


def add_parser(subparsers, summary: str) -> None:
    p = subparsers.add_parser(
        "sample", help=summary, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_depth_arguments(p)
    p.add_argument(
        "-k", "--k", type=count(), required=True, help=f"number of pixels to draw, 1 to {MAX_COUNT}"
    )
    add_single_flag(
        p,
        "--sampler",
        default=DEFAULT_SAMPLER,
        help=f"sampler name with options (default {DEFAULT_SAMPLER}, the best in the sampler "
        "study; 'geometry' is the paper's method), e.g. geometry:beta=4, stratified:weight=geometry, "
        "poisson-disk, mixture:lam=0.5, geometry:curvature=2,distance=kinect,edges=3 "
        f"(one of {SAMPLERS.describe()}, docs/plugins.md; see the description above)",
    )
    p.add_argument(
        "--labels",
        help="(H, W) integer class-id map, .npy or single-channel .png, "
        "for the semantic reliability term (e.g. --sampler geometry:semantic=nyu40)",
    )
    p.add_argument(
        "--given",
        help="the frame's own sparse depth for --sampler given: .npy (metres) or "
        "16-bit .png (--depth-scale units), 0 = no point",
    )
    add_normal_arguments(p)
    p.add_argument("--seed", type=seed, default=None, help="random seed, >= 0 (same seed, same pixels)")
    p.add_argument("--allow-fewer", action="store_true", help="take all drawable pixels if fewer than K")
    p.add_argument(
        "--out",
        required=True,
        help="sparse depth output, .npy (metres) or .png (16-bit, --depth-scale units)",
    )
    p.add_argument("--reliability-out", help="PNG of the sampler's per-pixel weights (geometric samplers)")
    p.add_argument("--preview", help="PNG of the RGB (or depth) with the sampled points")
    p.set_defaults(func=run)


def run(args) -> int:
    problems = Problems()
    with problems.check():
        if args.given and parse_spec(args.sampler)[0] != "given":
            raise ConfigError(
                f"--given is read by --sampler given only, not {args.sampler!r}; drop one of them"
            )
    for name in ("depth", "rgb", "labels", "given"):
        with problems.check():
            check_input_file(getattr(args, name), "--" + name)
    check_sampler_specs(problems, [args.sampler])
    outputs = command_outputs(args, "depth", "rgb", "intrinsics", "labels", "given")
    out = outputs.file(args.out, "--out", DEPTH_SUFFIXES)
    weights_out = (
        outputs.file(args.reliability_out, "--reliability-out", PNG) if args.reliability_out else None
    )
    preview = outputs.file(args.preview, "--preview", PNG) if args.preview else None
    with problems.check():
        outputs.check()
    problems.raise_any()
    depth, rgb, intrinsics = load_frame(args, (args.given,))
    labels = load_labels(args.labels) if args.labels else None
    given = None
    if args.given:
        scale = depth_scale_for(args, args.given, (args.depth,))
        given = load_depth(
            args.given, scale, allow_nonfinite=args.nonfinite_as_invalid, plausible=plausible_range(args)
        )
    result = sample(
        depth,
        args.k,
        sampler=args.sampler,
        intrinsics=intrinsics,
        seed=args.seed,
        rgb=rgb,
        labels=labels,
        given=given,
        allow_fewer=args.allow_fewer,
        **normal_options(args),
    )
    if weights_out or preview:
        from ..viz import save_preview_png, save_reliability_png  # matplotlib, only for pictures
    with outputs.commit() as staged:
        save_depth(staged[out], result.depth, scale=output_scale(args))
        if weights_out and result.weights is not None:
            save_reliability_png(staged[weights_out], result.weights, f"{result.sampler} weights")
        if preview:
            save_preview_png(
                staged[preview],
                as_background(depth, rgb),
                result.rows,
                result.cols,
                f"{result.sampler}: {result.k} samples",
            )
    if weights_out and result.weights is None:
        print(f"note: sampler {result.sampler!r} uses no weights; no reliability image written")
    print(f"wrote {result.k} samples ({result.sampler}) to {args.out}")
    return 0
