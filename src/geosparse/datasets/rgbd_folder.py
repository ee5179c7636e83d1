"""``rgbd-folder``: RGB-D frames stored as image files.

Two layouts are recognised under ``path``:

- **frame folders**: every sub-folder holding a colour image (``color``/``rgb``/``image`` with
  ``.png``/``.jpg``/``.jpeg``) and a depth map (``depth.png`` 16-bit or ``depth.npy`` metres) is
  one frame, named after the folder (``path`` itself may be such a folder: one frame);
- **paired directories**: ``path/color/`` (or ``rgb/``) and ``path/depth/`` with files of the
  same stem.

Depth scale (units per metre of integer depth) and intrinsics, per frame, come from the first
of: a ``camera.json`` in the frame folder, a ``camera.json`` in ``path``, and the options
``scale`` and ``intrinsics`` given to the reader. ``camera.json`` looks like
``{"depth_scale": 5000, "intrinsics": "tum"}``; ``intrinsics`` is anything
:meth:`Intrinsics.parse` takes (a preset, ``"fx,fy,cx,cy"``, a file name relative to the JSON)
or a list ``[fx, fy, cx, cy]``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from ..errors import ConfigError, DepthFileError, IntrinsicsError
from ..intrinsics import Intrinsics
from ..io import PNG_DEFAULT_SCALE, load_depth, load_rgb
from ..io import depth_range as io_depth_range
from ..validation import as_rgb
from .protocols import LazyFrames
from .registry import Frame, register_dataset

__all__ = ["open_rgbd_folder", "FrameFiles"]

COLOR_STEMS = ("color", "rgb", "image")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
DEPTH_SUFFIXES = (".png", ".npy")
CAMERA_FILE = "camera.json"


class FrameFiles:
    """Where one frame's files are: colour image, depth map, and the folder of its camera file."""

    def __init__(self, id: str, color: Path, depth: Path, folder: Path | None):
        self.id, self.color, self.depth, self.folder = id, color, depth, folder


@register_dataset("rgbd-folder")
def open_rgbd_folder(
    path,
    scale: float | None = None,
    intrinsics=None,
    protocol: str = "full",
    eigen_crop: bool = False,
    depth_range: str = "indoor",
) -> LazyFrames:
    """Frames of an RGB-D folder (see the module doc for layouts and camera precedence).

    Parameters
    ----------
    path : root folder.
    scale : depth units per metre for integer depth files without a camera file.
    intrinsics : preset, file, or ``"fx,fy,cx,cy"`` for frames without a camera file.
    protocol, eigen_crop : see :mod:`geosparse.datasets.protocols`.
    depth_range : the median depth the sensor sees, for the check of the depth scale
        (:func:`~geosparse.io.depth_range`: ``indoor``, ``outdoor`` or ``"LO:HI"`` metres).

    Examples
    --------
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> import numpy as np
    >>> from PIL import Image
    >>> from geosparse.datasets import open_dataset
    >>> root = Path(tempfile.mkdtemp())
    >>> (root / "wall").mkdir()
    >>> Image.fromarray(np.full((24, 32), 2000, np.uint16)).save(root / "wall" / "depth.png")  # mm
    >>> Image.fromarray(np.zeros((24, 32, 3), np.uint8)).save(root / "wall" / "color.png")
    >>> camera = {"depth_scale": 1000, "intrinsics": "30,30,16,12"}  # fx, fy, cx, cy
    >>> _ = (root / "wall" / "camera.json").write_text(json.dumps(camera))
    >>> frames = open_dataset("rgbd-folder", path=root)
    >>> frames.ids, float(frames[0].depth[0, 0]), frames[0].intrinsics.fx
    (['wall'], 2.0, 30.0)
    """
    plausible = io_depth_range(depth_range)
    root = Path(path)
    if not root.is_dir():
        raise DepthFileError(f"rgbd-folder path {root} is not a folder")
    files = {f.id: f for f in _find_frames(root)}
    if not files:
        raise DepthFileError(
            f"no frames found in {root}: expected sub-folders with color.png|jpg + depth.png, "
            "or color/ and depth/ folders with matching file names"
        )
    root_camera = _read_camera_file(root / CAMERA_FILE)
    default_intrinsics = None if intrinsics is None else Intrinsics.parse(intrinsics)

    def load(frame_id: str) -> Frame:
        f = files[frame_id]
        frame_scale, frame_intr = _camera_for(f, root_camera, scale, default_intrinsics)
        # .npy depth is float metres already; the scale is for integer PNG units
        depth = load_depth(
            f.depth, None if f.depth.suffix.lower() == ".npy" else frame_scale, plausible=plausible
        )
        rgb = as_rgb(load_rgb(f.color), depth)
        frame_intr.check_image(depth.shape)
        return Frame(frame_id, rgb, depth, depth, frame_intr, extra={"source": str(f.depth.parent)})

    return LazyFrames(sorted(files), load, protocol, eigen_crop)


def _find_frames(root: Path) -> list[FrameFiles]:
    single = _frame_in_folder(root)
    if single is not None:
        return [FrameFiles(root.name, *single, root)]
    paired = _paired_directories(root)
    if paired:
        return paired
    frames = []
    for sub in sorted(p for p in root.iterdir() if p.is_dir()):
        found = _frame_in_folder(sub)
        if found is not None:
            frames.append(FrameFiles(sub.name, *found, sub))
    return frames


def _frame_in_folder(folder: Path) -> tuple[Path, Path] | None:
    color = next(
        (folder / f"{s}{x}" for s in COLOR_STEMS for x in IMAGE_SUFFIXES if (folder / f"{s}{x}").is_file()),
        None,
    )
    depth = next((folder / f"depth{x}" for x in DEPTH_SUFFIXES if (folder / f"depth{x}").is_file()), None)
    return (color, depth) if color and depth else None


def _paired_directories(root: Path) -> list[FrameFiles]:
    color_dir = next((root / s for s in COLOR_STEMS if (root / s).is_dir()), None)
    depth_dir = root / "depth"
    if color_dir is None or not depth_dir.is_dir():
        return []
    colors = {p.stem: p for p in color_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES}
    depths = {p.stem: p for p in depth_dir.iterdir() if p.suffix.lower() in DEPTH_SUFFIXES}
    return [
        FrameFiles(stem, colors[stem], depths[stem], None) for stem in sorted(colors.keys() & depths.keys())
    ]


def _read_camera_file(path: Path) -> dict | None:
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DepthFileError(f"cannot read camera file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a JSON object with 'depth_scale' and/or 'intrinsics'")
    camera = {}
    if "depth_scale" in data:
        camera["scale"] = _camera_scale(data["depth_scale"], path)
    if "intrinsics" in data:
        camera["intrinsics"] = _parse_camera_intrinsics(data["intrinsics"], path)
    return camera


def _camera_scale(value, path: Path) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ConfigError(
            f"{path}: depth_scale must be a positive number of depth units per metre (1000 for "
            f"millimetres, 5000 for TUM), got {value!r}"
        )
    return float(value)


def _parse_camera_intrinsics(value, path: Path) -> Intrinsics:
    folder = path.parent
    if isinstance(value, list):
        try:
            values = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            values = np.empty(0)
        if values.shape == (3, 3):
            return Intrinsics.from_matrix(values)
        if values.shape != (4,):
            raise IntrinsicsError(
                f"{path}: intrinsics list must be [fx, fy, cx, cy] or a 3x3 matrix of numbers, got {value!r}"
            )
        return Intrinsics(*values)
    if not isinstance(value, str):
        raise IntrinsicsError(
            f"{path}: intrinsics must be a preset name, 'fx,fy,cx,cy', a file name or a list "
            f"[fx, fy, cx, cy], got {value!r}"
        )
    beside = folder / value
    return Intrinsics.parse(beside if os.path.isfile(beside) else value)  # isfile: False for any bad name


def _camera_for(files: FrameFiles, root_camera, scale, intrinsics) -> tuple[float, Intrinsics]:
    """Depth scale and intrinsics of one frame, by the precedence of the module doc."""
    frame_camera = _read_camera_file(files.folder / CAMERA_FILE) if files.folder else None
    sources = [frame_camera or {}, root_camera or {}, {"scale": scale, "intrinsics": intrinsics}]
    frame_scale = next((s["scale"] for s in sources if s.get("scale") is not None), PNG_DEFAULT_SCALE)
    frame_intr = next((s["intrinsics"] for s in sources if s.get("intrinsics") is not None), None)
    if frame_intr is None:
        raise IntrinsicsError(
            f"no intrinsics for frame {files.id!r}: add a {CAMERA_FILE} beside it or pass "
            "intrinsics=PRESET|FILE|fx,fy,cx,cy (CLI: --dataset-option intrinsics=tum)"
        )
    return frame_scale, frame_intr
