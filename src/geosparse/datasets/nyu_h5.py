"""``nyu-h5``: NYU Depth v2 as sparse-to-dense's HDF5 files (Ma & Karaman 2018), the layout most
NYU training code in the field reads.

One ``.h5`` file per frame, ``nyudepthv2/train/SCENE/NNNNN.h5`` and ``nyudepthv2/val/official/NNNNN.h5``
(the val folder is the official 654 test frames), each holding

- ``rgb``: (3, H, W) uint8, channels first;
- ``depth``: (H, W) float metres (the in-painted depth of the labeled set), 0 = missing.

Frames come out as RGB (H, W, 3) uint8 and depth (H, W) float32 metres, GT = depth, with the NYU
colour camera's intrinsics (the ``nyu`` preset) for 640×480 files; files of another size need
``intrinsics=``. Frame ids are the file paths below the split folder without ``.h5``
(``official/00001``), sorted.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from ..errors import DepthFileError, IntrinsicsError
from ..intrinsics import Intrinsics
from ..io import MAX_PIXELS_VARIABLE, check_input_file, max_pixels
from ..validation import as_depth, as_rgb
from .protocols import LazyFrames
from .registry import Frame, register_dataset

__all__ = ["open_nyu_h5", "read_h5_frame"]

SPLIT_FOLDERS = ("train", "val")


@register_dataset("nyu-h5")
def open_nyu_h5(
    path,
    split: Literal["train", "val"] | None = None,
    intrinsics: str | None = None,
    protocol: str = "full",
    eigen_crop: bool = False,
) -> LazyFrames:
    """Frames of sparse-to-dense's NYU ``.h5`` files.

    Parameters
    ----------
    path : the ``nyudepthv2`` folder (with ``split``), a folder of ``.h5`` files (searched
        recursively), or one ``.h5`` file.
    split : ``train`` or ``val`` (the official 654 test frames): the sub-folder of ``path``.
    intrinsics : preset, file or ``"fx,fy,cx,cy"``; default the ``nyu`` colour camera, which
        fits 640×480 files only.
    protocol, eigen_crop : see :mod:`geosparse.datasets.protocols` (``marigold-dc-nyu`` and the
        Eigen crop apply as to the labeled file).
    """
    root = Path(path)
    if split is not None:
        root = root / split
        if not root.is_dir():
            raise DepthFileError(
                f"{path} has no {split}/ folder; give the nyudepthv2 folder, or leave out split "
                "and give the folder of .h5 files itself"
            )
    if root.is_file():
        files = {root.stem: root}
    elif root.is_dir():
        files = {p.relative_to(root).with_suffix("").as_posix(): p for p in sorted(root.rglob("*.h5"))}
    else:
        raise DepthFileError(f"nyu-h5 path {root} does not exist")
    if not files:
        raise DepthFileError(f"no .h5 files under {root}: expected SCENE/NNNNN.h5 with 'rgb' and 'depth'")
    camera = None if intrinsics is None else Intrinsics.parse(intrinsics)

    def load(frame_id: str) -> Frame:
        rgb, depth = read_h5_frame(files[frame_id])
        h, w = depth.shape
        intr = camera or _default_camera(files[frame_id], w, h)
        intr.check_image(depth.shape)
        return Frame(frame_id, rgb, depth, depth, intr, extra={"source": str(files[frame_id])})

    return LazyFrames(sorted(files), load, protocol, eigen_crop)


def read_h5_frame(path) -> tuple[np.ndarray, np.ndarray]:
    """RGB (H, W, 3) uint8 and depth (H, W) float32 metres of one sparse-to-dense ``.h5`` file."""
    import h5py

    path = check_input_file(path, "NYU .h5 file")
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise DepthFileError(f"cannot open {path} as HDF5: {exc}") from None
    with h5:
        missing = [name for name in ("rgb", "depth") if not isinstance(h5.get(name), h5py.Dataset)]
        if missing:
            raise DepthFileError(
                f"{path} lacks the datasets {missing}; a sparse-to-dense file has rgb and depth"
            )
        rgb, depth = h5["rgb"], h5["depth"]
        if rgb.ndim != 3 or rgb.shape[0] != 3 or rgb.dtype != np.uint8:
            raise DepthFileError(f"{path}: 'rgb' is {rgb.dtype} {rgb.shape}, expected (3, H, W) uint8")
        if depth.shape != rgb.shape[1:] or not np.issubdtype(depth.dtype, np.floating):
            raise DepthFileError(
                f"{path}: 'depth' is {depth.dtype} {depth.shape}, expected (H, W) = {rgb.shape[1:]} "
                "float metres"
            )
        limit = max_pixels()
        if limit is not None and depth.size > limit:
            raise DepthFileError(
                f"{path}: {depth.shape[1]}x{depth.shape[0]} pixels is more than the limit of {limit}; "
                f"to read larger frames set {MAX_PIXELS_VARIABLE}=N (0 for no limit)"
            )
        depth = as_depth(np.asarray(depth), name=f"depth in {path}")
        return as_rgb(np.ascontiguousarray(np.asarray(rgb).transpose(1, 2, 0)), depth), depth


def _default_camera(path: Path, width: int, height: int) -> Intrinsics:
    nyu = Intrinsics.preset("nyu")
    if (width, height) != (nyu.width, nyu.height):
        raise IntrinsicsError(
            f"{path} is {width}x{height}, not the 640x480 of the NYU camera; give its intrinsics "
            "(intrinsics=fx,fy,cx,cy; CLI: --dataset-option intrinsics=...)"
        )
    return nyu
