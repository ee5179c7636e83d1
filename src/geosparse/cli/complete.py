"""``geosparse complete``: dense depth from one RGB image and its sparse depth, with any backend."""

from __future__ import annotations

import numpy as np

from ..completion import BACKENDS, check_inputs, complete_with_uncertainty, get_backend
from ..errors import ConfigError
from ..intrinsics import Intrinsics
from ..io import load_depth, load_rgb, save_depth
from ..viz import new_figure, robust_range, save_figure, show_depth, show_error, show_samples
from .common import (
    DEPTH_SUFFIXES,
    PNG,
    add_scale_arguments,
    command_outputs,
    input_scale,
    output_scale,
    plausible_range,
)
from .preflight import Problems, check_backend_specs, check_input_file
from .vocabulary import add_single_flag


def add_parser(subparsers, summary: str) -> None:
    p = subparsers.add_parser("complete", help=summary, description=__doc__)
    p.add_argument("--rgb", required=True, help="colour image (PNG/JPEG)")
    p.add_argument(
        "--sparse",
        required=True,
        help="sparse depth of the same size, 0 = none: .npy (metres) or 16-bit .png (--depth-scale units)",
    )
    p.add_argument(
        "--intrinsics", help="camera intrinsics, for backends that use them (preset, file or fx,fy,cx,cy)"
    )
    add_scale_arguments(p)
    p.add_argument(
        "--nonfinite-as-invalid",
        action="store_true",
        help="treat NaN/inf sparse depth as missing instead of rejecting the file",
    )
    add_single_flag(
        p,
        "--backend",
        required=True,
        help="backend with options, e.g. marigold-dc:steps=50,ensemble=10, or your own as "
        "py:package.module:factory[,key=value] or py:path/to/file.py:factory "
        f"({BACKENDS.describe()}; installed plugins' included, docs/plugins.md)",
    )
    p.add_argument("--out", required=True, help="dense depth output, .npy (metres) or .png (16-bit)")
    p.add_argument(
        "--uncertainty-out",
        help="the half-width of the backend's 68 %% predictive interval per pixel, in metres: .npy, "
        "or 16-bit .png (--depth-scale units); for backends that predict it (learned)",
    )
    p.add_argument(
        "--preview", help="PNG with the image, the sparse points, the dense depth (and its uncertainty)"
    )
    p.set_defaults(func=run)


def run(args) -> int:
    outputs = command_outputs(args, "rgb", "sparse", "intrinsics")
    out = outputs.file(args.out, "--out", DEPTH_SUFFIXES)
    preview = outputs.file(args.preview, "--preview", PNG) if args.preview else None
    uncertainty_out = (
        outputs.file(args.uncertainty_out, "--uncertainty-out", DEPTH_SUFFIXES)
        if args.uncertainty_out
        else None
    )
    problems = Problems()
    for name in ("rgb", "sparse"):
        with problems.check():
            check_input_file(getattr(args, name), "--" + name)
    check_backend_specs(problems, [args.backend])
    with problems.check():
        outputs.check()
    problems.raise_any()
    sparse = load_depth(
        args.sparse,
        input_scale(args),
        allow_nonfinite=args.nonfinite_as_invalid,
        plausible=plausible_range(args),
    )
    rgb, sparse = check_inputs(load_rgb(args.rgb), sparse)
    intrinsics = None
    if args.intrinsics:
        intrinsics = Intrinsics.parse(args.intrinsics)
        intrinsics.check_image(sparse.shape)
    backend = get_backend(args.backend)
    if uncertainty_out and not hasattr(backend, "complete_with_uncertainty"):
        raise ConfigError(
            f"backend {backend.name!r} predicts no uncertainty; leave out --uncertainty-out "
            "or use --backend learned"
        )
    completion = complete_with_uncertainty(backend, rgb, sparse, intrinsics)
    if uncertainty_out and not completion.has_uncertainty:
        raise ConfigError(
            "this checkpoint has no uncertainty channel; leave out --uncertainty-out or use "
            "a model trained with uncertainty (the shipped one)"
        )
    dense = completion.depth
    with outputs.commit() as staged:
        save_depth(staged[out], dense, scale=output_scale(args))
        if uncertainty_out:
            save_depth(staged[uncertainty_out], completion.half_width_68, scale=output_scale(args))
        if preview:
            save_completion_png(staged[preview], rgb, sparse, dense, backend.name, completion.half_width_68)
    bounded = f", {completion.bounded} pixels held to the output bound" if completion.bounded else ""
    print(
        f"wrote {dense.shape[1]}x{dense.shape[0]} dense depth ({backend.name}, "
        f"{np.count_nonzero(sparse)} sparse points{bounded}) to {args.out}"
        + (f" and its 68 % interval half-width to {args.uncertainty_out}" if uncertainty_out else "")
    )
    return 0


def save_completion_png(
    path,
    rgb: np.ndarray,
    sparse: np.ndarray,
    dense: np.ndarray,
    backend: str,
    half_width_68: np.ndarray | None = None,
):
    """Three panels: RGB with the sparse points, sparse depth, dense depth (same colour scale,
    metres); a fourth with the 68 % interval half-width (metres) when it is given."""
    h, w = sparse.shape
    panels = 3 if half_width_68 is None else 4
    fig = new_figure(5.0 * panels, 5.0 * h / w + 0.6)
    rows, cols = np.nonzero(sparse)
    vmin, vmax = robust_range(sparse, dense)  # one colour range for both depth panels
    show_samples(fig.add_subplot(1, panels, 1), rgb, rows, cols, f"{rows.size} sparse points")
    show_depth(fig.add_subplot(1, panels, 2), sparse, "sparse depth", vmin, vmax)
    show_depth(fig.add_subplot(1, panels, 3), dense, f"{backend} completion", vmin, vmax)
    if half_width_68 is not None:
        show_error(
            fig.add_subplot(1, panels, 4),
            half_width_68,
            "uncertainty: 68 % half-width",
            vmax=float(np.percentile(half_width_68, 99)),
        )
    return save_figure(fig, path)
