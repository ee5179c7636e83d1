"""``geosparse reliability``: the per-pixel geometric reliability map of a depth map."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..geometry import DEFAULT_BETA, reliability
from ..io import load_labels
from ..options import parse_spec
from ..viz import save_reliability_png
from .common import (
    PNG,
    add_depth_arguments,
    add_normal_arguments,
    command_outputs,
    load_frame,
    normal_options,
)


def add_parser(subparsers, summary: str) -> None:
    p = subparsers.add_parser("reliability", help=summary, description=__doc__)
    add_depth_arguments(p, rgb=False, writes_depth=False)
    add_normal_arguments(p)
    p.add_argument(
        "--terms",
        default="",
        help="optional reliability terms multiplied in, e.g. curvature=2,distance=kinect,edges=3,"
        "semantic=nyu40 (formulas: geosparse sample --help); default none",
    )
    p.add_argument("--labels", help="(H, W) integer class-id map, .npy or .png, for semantic=...")
    p.add_argument("--out", required=True, help="colour-mapped PNG (bright = reliable) with a colour bar")
    p.add_argument("--npy", help="also write the (H, W) float32 scores as .npy")
    p.set_defaults(func=run)


def run(args) -> int:
    outputs = command_outputs(args, "depth", "intrinsics", "labels")
    picture = outputs.file(args.out, "--out", PNG)
    scores = outputs.file(args.npy, "--npy", (".npy",)) if args.npy else None
    outputs.check()
    depth, _, intrinsics = load_frame(args)
    _, terms = parse_spec("terms:" + args.terms)
    labels = load_labels(args.labels) if args.labels else None
    try:
        score = reliability(depth, intrinsics, labels=labels, **terms, **normal_options(args))
    except TypeError as exc:
        raise ConfigError(f"--terms: {exc}") from None
    beta = normal_options(args).get("beta", DEFAULT_BETA)
    title = rf"reliability $\cos^{{{beta:g}}}\theta$" + (f" · {args.terms}" if terms else "")
    with outputs.commit() as staged:
        save_reliability_png(staged[picture], score, title)
        if scores:
            with open(staged[scores], "wb") as fh:
                np.save(fh, score)
    print(f"wrote {args.out} (mean reliability {float(score[score > 0].mean()):.3f})")
    return 0
