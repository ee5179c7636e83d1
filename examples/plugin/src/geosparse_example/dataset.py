"""``npz-folder``: frames stored one per ``.npz`` file, a dataset reader in a few lines.

Each ``NAME.npz`` holds ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres (0 = missing)
and ``intrinsics`` (4,) fx, fy, cx, cy in pixels; the frame id is NAME. geosparse's reader
contract: a factory whose annotated keyword parameters are the reader's options, returning a
sequence of :class:`geosparse.datasets.Frame` (``len``, indexing; an ``ids`` list lets the
runner select frames without loading them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from geosparse import DepthFileError, Intrinsics
from geosparse.datasets import Frame


class NpzFolder:
    def __init__(self, root: Path, max_depth: float):
        self.root, self.max_depth = root, max_depth
        self.ids = sorted(p.stem for p in root.glob("*.npz"))
        if not self.ids:
            raise DepthFileError(f"{root} holds no .npz frame; write NAME.npz with rgb, depth, intrinsics")

    def __len__(self) -> int:
        return len(self.ids)

    def __getitem__(self, index: int) -> Frame:
        frame_id = self.ids[index]
        with np.load(self.root / f"{frame_id}.npz") as data:
            rgb, depth = data["rgb"], data["depth"].astype(np.float32)
            fx, fy, cx, cy = (float(v) for v in data["intrinsics"])
        depth = np.where(depth <= self.max_depth, depth, 0).astype(np.float32)
        return Frame(frame_id, rgb, depth, depth, Intrinsics(fx, fy, cx, cy))


def open_npz_folder(path: str, max_depth: float = 10.0) -> NpzFolder:
    """The frames of the folder ``path``; depths beyond ``max_depth`` metres count as missing."""
    root = Path(path)
    if not root.is_dir():
        raise DepthFileError(f"{root} is not a folder; pass the folder of the .npz frames as path=")
    return NpzFolder(root, float(max_depth))
