"""``geosparse complete``: dense depth from one RGB image and its sparse depth, with any backend."""

from __future__ import annotations

import numpy as np

from ..completion import available_backends, check_inputs, get_backend
from ..intrinsics import Intrinsics
from ..io import load_depth, load_rgb, save_depth
from ..viz import new_figure, save_figure, show_depth, show_samples
from .common import DEPTH_SUFFIXES, PNG, command_outputs


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("complete", help="complete sparse depth to dense depth guided by the RGB image",
                              description=__doc__)
    p.add_argument("--rgb", required=True, help="colour image (PNG/JPEG)")
    p.add_argument("--sparse", required=True,
                   help="sparse depth of the same size, 0 = none: .npy (metres) or 16-bit .png "
                   "(--depth-scale units)")
    p.add_argument("--intrinsics",
                   help="camera intrinsics, for backends that use them (preset, file or fx,fy,cx,cy)")
    p.add_argument("--depth-scale", type=float, default=None,
                   help="units per metre of integer depth files, in and out (default 1000 = millimetres)")
    p.add_argument("--nonfinite-as-invalid", action="store_true",
                   help="treat NaN/inf sparse depth as missing instead of rejecting the file")
    p.add_argument("--backend", required=True,
                   help="backend with options, e.g. marigold-dc:steps=50,ensemble=10 "
                   f"({', '.join(available_backends())})")
    p.add_argument("--out", required=True, help="dense depth output, .npy (metres) or .png (16-bit)")
    p.add_argument("--preview", help="PNG with the image, the sparse points and the dense depth")
    p.set_defaults(func=run)


def run(args) -> int:
    outputs = command_outputs(args, "rgb", "sparse", "intrinsics")
    out = outputs.file(args.out, "--out", DEPTH_SUFFIXES)
    preview = outputs.file(args.preview, "--preview", PNG) if args.preview else None
    outputs.check()
    sparse = load_depth(args.sparse, args.depth_scale, allow_nonfinite=args.nonfinite_as_invalid)
    rgb, sparse = check_inputs(load_rgb(args.rgb), sparse)
    intrinsics = None
    if args.intrinsics:
        intrinsics = Intrinsics.parse(args.intrinsics)
        intrinsics.check_image(sparse.shape)
    backend = get_backend(args.backend)
    dense = backend.complete(rgb, sparse, intrinsics)
    with outputs.commit() as staged:
        save_depth(staged[out], dense, scale=args.depth_scale or 1000.0)
        if preview:
            save_completion_png(staged[preview], rgb, sparse, dense, backend.name)
    print(f"wrote {dense.shape[1]}x{dense.shape[0]} dense depth ({backend.name}, "
          f"{np.count_nonzero(sparse)} sparse points) to {args.out}")
    return 0


def save_completion_png(path, rgb: np.ndarray, sparse: np.ndarray, dense: np.ndarray, backend: str):
    """Three panels: RGB with the sparse points, sparse depth, dense depth (same colour scale, metres)."""
    h, w = sparse.shape
    fig = new_figure(15.0, 5.0 * h / w + 0.6)
    rows, cols = np.nonzero(sparse)
    vmin, vmax = float(dense[dense > 0].min(initial=np.inf)), float(dense.max())
    vmin = min(vmin, float(sparse[sparse > 0].min()))
    vmax = max(vmax, float(sparse.max()))
    show_samples(fig.add_subplot(1, 3, 1), rgb, rows, cols, f"{rows.size} sparse points")
    show_depth(fig.add_subplot(1, 3, 2), sparse, "sparse depth [m]", vmin, vmax)
    show_depth(fig.add_subplot(1, 3, 3), dense, f"{backend} [m]", vmin, vmax)
    return save_figure(fig, path)
