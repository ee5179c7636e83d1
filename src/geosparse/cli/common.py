"""Arguments and loading steps shared by several sub-commands."""

from __future__ import annotations

import argparse

import numpy as np

from ..errors import ConfigError, InvalidDepthError
from ..geometry import DEFAULT_BETA, DEFAULT_NORMALS
from ..intrinsics import Intrinsics
from ..io import DEPTH_RANGES, PNG_DEFAULT_SCALE, depth_range, load_depth, load_rgb, takes_scale
from ..limits import MAX_COUNT, MAX_SEED, check_count, check_minutes, check_seconds, check_seed_value
from ..outputs import OutputSet
from ..validation import as_rgb

__all__ = [
    "add_depth_arguments",
    "add_normal_arguments",
    "add_scale_arguments",
    "load_frame",
    "depth_scale_for",
    "input_scale",
    "output_scale",
    "plausible_range",
    "normal_options",
    "seed",
    "count",
    "counts",
    "seeds",
    "minutes",
    "seconds",
    "frame_size",
    "command_outputs",
    "DEPTH_SUFFIXES",
    "PNG",
]

#: Suffixes of depth outputs (``save_depth``) and of pictures.
DEPTH_SUFFIXES = (".npy", ".png")
PNG = (".png",)


def add_depth_arguments(parser: argparse.ArgumentParser, rgb: bool = True, writes_depth: bool = True) -> None:
    parser.add_argument(
        "--depth", required=True, help="depth map: 16-bit .png, .npy (metres) or NYU raw .pgm"
    )
    if rgb:
        parser.add_argument(
            "--rgb", help="colour image of the same size (for previews and image-guided samplers)"
        )
    parser.add_argument(
        "--intrinsics",
        required=True,
        help="preset (nyu, nyu-depth, nyu-crop, tum, primesense), a 3x3 matrix file, "
        "an Open3D camera JSON, or fx,fy,cx,cy",
    )
    add_scale_arguments(parser, writes_depth)
    parser.add_argument(
        "--nonfinite-as-invalid",
        action="store_true",
        help="treat NaN/inf depth as missing instead of rejecting the file",
    )


def add_scale_arguments(parser: argparse.ArgumentParser, writes_depth: bool = True) -> None:
    """``--depth-scale`` (in and out), ``--input-depth-scale``, ``--output-depth-scale`` (with
    ``writes_depth``) and ``--depth-range``."""
    both = " and of the 16-bit PNGs written" if writes_depth else ""
    parser.add_argument(
        "--depth-scale",
        type=float,
        default=None,
        help=f"units per metre of integer depth files read{both} (default 1000 = millimetres; "
        "TUM: 5000; KITTI, VOID: 256)",
    )
    parser.add_argument(
        "--input-depth-scale",
        type=float,
        default=None,
        help="units per metre of the integer depth files read (instead of --depth-scale)",
    )
    if writes_depth:
        parser.add_argument(
            "--output-depth-scale",
            type=float,
            default=None,
            help="units per metre of the 16-bit PNGs written (instead of --depth-scale; default 1000)",
        )
    parser.add_argument(
        "--depth-range",
        default=None,
        metavar="RANGE",
        help=f"median depth to expect of the sensor, for the check of the depth scale: "
        f"{', '.join(f'{k} ({lo:g}-{hi:g} m)' for k, (lo, hi) in DEPTH_RANGES.items())} or LO:HI "
        "metres (default indoor)",
    )


def _one_scale(args: argparse.Namespace, specific: str) -> float | None:
    value = getattr(args, specific, None)
    if value is not None and args.depth_scale is not None:
        flag = "--" + specific.replace("_", "-")
        raise ConfigError(
            f"--depth-scale sets the scale of input and output; give either it or {flag}, not both"
        )
    return value if value is not None else args.depth_scale


def input_scale(args: argparse.Namespace) -> float | None:
    """Units per metre of the integer depth files read: ``--input-depth-scale`` or ``--depth-scale``."""
    return _one_scale(args, "input_depth_scale")


def output_scale(args: argparse.Namespace) -> float:
    """Units per metre of the 16-bit PNGs written: ``--output-depth-scale``, ``--depth-scale`` or 1000."""
    value = _one_scale(args, "output_depth_scale")
    return PNG_DEFAULT_SCALE if value is None else value


def plausible_range(args: argparse.Namespace) -> tuple[float, float]:
    """``--depth-range`` as (low, high) metres (default ``indoor``)."""
    return depth_range(args.depth_range or "indoor")


def add_normal_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--window",
        type=int,
        default=None,
        help=f"odd pixel window of the PCA neighbourhood (default {DEFAULT_NORMALS.window})",
    )
    group.add_argument(
        "--radius", type=float, default=None, help="metric neighbourhood radius in metres instead of a window"
    )
    parser.add_argument(
        "--min-points",
        type=int,
        default=None,
        help=f"fewest neighbours for a normal (default {DEFAULT_NORMALS.min_points})",
    )
    parser.add_argument(
        "--beta",
        type=float,
        default=None,
        help=f"exponent of cos^beta theta (default {DEFAULT_BETA:g}, chosen by the beta sweep)",
    )


def normal_options(args: argparse.Namespace) -> dict:
    """The normal/reliability options the user set explicitly."""
    names = ("window", "radius", "min_points", "beta")
    return {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}


def depth_scale_for(args: argparse.Namespace, path, others=()) -> float | None:
    """The input scale (``--input-depth-scale`` or ``--depth-scale``) for the depth file ``path``, or None.

    The scale is for integer depth (16-bit PNG, integer .npy). A file in metres (float .npy) or
    with a fixed conversion (.pgm) gets none when one of the command's other depth files
    (``others``, paths or None) holds integer depth: the scale is for that one. Otherwise it
    gets the scale, so that :func:`~geosparse.io.load_depth` refuses a scale that applies to
    no file of the command.
    """
    scale = input_scale(args)
    if scale is None or takes_scale(path):
        return scale
    return None if any(takes_scale(other) for other in others if other) else scale


def load_frame(args: argparse.Namespace, other_depths=()):
    """Depth (float32 m), RGB (uint8 or None) and intrinsics from the common arguments.

    ``other_depths``: the command's other depth files, for :func:`depth_scale_for`.
    """
    scale = depth_scale_for(args, args.depth, other_depths)
    depth = load_depth(
        args.depth, scale, allow_nonfinite=args.nonfinite_as_invalid, plausible=plausible_range(args)
    )
    rgb = None
    if getattr(args, "rgb", None):
        rgb = as_rgb(load_rgb(args.rgb), depth)
    intrinsics = Intrinsics.parse(args.intrinsics)
    intrinsics.check_image(depth.shape)
    if not (depth > 0).any():
        raise InvalidDepthError(
            f"depth {args.depth} has no valid pixel (all zero); check the file and --depth-scale"
        )
    return depth, rgb, intrinsics


def seed(text: str) -> int:
    """argparse type of a seed: an integer from 0 to MAX_SEED (NumPy takes no negative seeds)."""
    return _checked(text, lambda v: check_seed_value(v, "value"), int)


def count(low: int = 1, high: int = MAX_COUNT):
    """argparse type of a count: an integer from ``low`` to ``high`` (:mod:`geosparse.limits`)."""

    def parse(text: str) -> int:
        return _checked(text, lambda v: check_count(v, "value", low, high), int)

    parse.__name__ = "count"  # argparse names the type in its message
    return parse


def minutes(text: str) -> float:
    """argparse type of a training time: finite minutes in (0, MAX_MINUTES]."""
    return _checked(text, lambda v: check_minutes(v, "value"), float)


def seconds(text: str) -> float:
    """argparse type of a time limit: finite seconds in (0, MAX_SECONDS]."""
    return _checked(text, lambda v: check_seconds(v, "value"), float)


def counts(text: str, what: str, low: int = 1, high: int = MAX_COUNT) -> list[int]:
    """Comma-separated counts (``--k 100,200``), each an integer from ``low`` to ``high``."""
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
        return [check_count(v, what, low, high) for v in values]
    except (ValueError, ConfigError):
        raise ConfigError(
            f"{what} must be comma-separated integers from {low} to {high}, got {_short(text)}"
        ) from None


def seeds(text: str, what: str = "--seeds") -> list[int]:
    """Comma-separated seeds, each an integer from 0 to MAX_SEED."""
    return counts(text, what, 0, MAX_SEED)


def _checked(text: str, check, cast):
    try:
        return check(cast(text.strip()))
    except (ValueError, OverflowError):  # int('1e3'), float('x'): not a number of that kind
        pass
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).replace("value must be", "must be", 1)) from None
    try:
        check(text)  # the check's own wording of what is wanted
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc).replace("value must be", "must be", 1)) from None
    raise argparse.ArgumentTypeError(f"cannot read {text!r}")  # pragma: no cover


def _short(text: str) -> str:
    return repr(text) if len(text) <= 40 else repr(text[:20] + "..." + text[-8:])


def frame_size(text: str) -> tuple[int, int]:
    """``--size WxH`` (e.g. ``160x120``) as (width, height) pixels; the callers check the range."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--size must look like 160x120, got {text!r}") from None
    return width, height


def command_outputs(args: argparse.Namespace, *inputs: str) -> OutputSet:
    """An :class:`OutputSet` with the command's input files registered, by argument name
    (``"depth"`` is ``--depth``); arguments that are not given or name no file are skipped."""
    outputs = OutputSet()
    for name in inputs:
        outputs.input(getattr(args, name, None), "--" + name.replace("_", "-"))
    return outputs


def as_background(depth: np.ndarray, rgb: np.ndarray | None) -> np.ndarray:
    return rgb if rgb is not None else depth
