"""``marigold-folder``: Marigold-DC's processed evaluation layout (docs/method.md, Data).

``path/rgb/NAME.png`` (or .jpg), ``path/gt/NAME.npy`` (float metres, 0 = invalid),
``path/intrinsics/NAME.txt`` (3×3 matrix) and, optionally, ``path/sparse/NAME.npy`` (their
fixed sparse input, kept in ``frame.extra["sparse"]``). Frames are already at the protocol's
size, so the default protocol is ``full``; depth to sample from and GT are both ``gt``.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import DepthFileError
from ..intrinsics import Intrinsics
from ..io import load_depth, load_rgb
from ..validation import as_rgb
from .protocols import LazyFrames
from .registry import Frame, register_dataset

__all__ = ["open_marigold_folder"]

RGB_SUFFIXES = (".png", ".jpg", ".jpeg")


@register_dataset("marigold-folder")
def open_marigold_folder(path, protocol: str = "full", eigen_crop: bool = False) -> LazyFrames:
    """Frames of a Marigold-DC processed folder; ids are the file stems, sorted."""
    root = Path(path)
    for sub in ("rgb", "gt", "intrinsics"):
        if not (root / sub).is_dir():
            raise DepthFileError(f"{root} is not a Marigold-DC folder: it has no {sub}/ sub-folder")
    rgbs = {p.stem: p for p in (root / "rgb").iterdir() if p.suffix.lower() in RGB_SUFFIXES}
    gts = {p.stem for p in (root / "gt").glob("*.npy")}
    intrs = {p.stem for p in (root / "intrinsics").glob("*.txt")}
    ids = sorted(rgbs.keys() & gts & intrs)
    unmatched = (rgbs.keys() | gts | intrs) - set(ids)
    if unmatched:
        raise DepthFileError(
            f"{root}: {len(unmatched)} names lack one of rgb/, gt/, intrinsics/ "
            f"(e.g. {sorted(unmatched)[0]!r})"
        )

    def load(frame_id: str) -> Frame:
        gt = load_depth(root / "gt" / f"{frame_id}.npy")
        rgb = as_rgb(load_rgb(rgbs[frame_id]), gt)
        h, w = gt.shape
        intrinsics = Intrinsics.from_file(root / "intrinsics" / f"{frame_id}.txt").with_size(w, h)
        extra = {}
        sparse = root / "sparse" / f"{frame_id}.npy"
        if sparse.is_file():
            extra["sparse"] = load_depth(sparse)
        return Frame(frame_id, rgb, gt, gt, intrinsics, extra=extra)

    return LazyFrames(ids, load, protocol, eigen_crop)
