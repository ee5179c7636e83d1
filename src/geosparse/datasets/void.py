"""``void``: the VOID dataset (Wong et al. 2020), sparse depth from visual-inertial odometry.

The release layout: ``void_release/void_{150,500,1500}/data/SEQUENCE/`` with

- ``image/T.png``: the RGB frame (640×480, RealSense D435i);
- ``sparse_depth/T.png``: the VIO points (XIVO), 16-bit ``metres = value / 256``, 0 = no point;
  150, 500 or 1500 per frame by the folder's density. They are the frame's given points
  (``frame.extra["sparse"]``, what the ``given`` sampler takes); ``validity_map/T.png``, where
  present, marks the same pixels (0 or 256) and a point outside it is refused as a corrupt file;
- ``ground_truth/T.png``: the active-stereo depth, same units, 0 = none (metrics count its
  valid pixels only); also the depth the other samplers draw from (``depth=sparse_depth`` for
  the VIO points themselves);
- ``K.txt``: the sequence's 3×3 camera matrix.

``split=train|test`` keeps the frames listed in ``{split}_image.txt`` of the density folder
(paths ending ``SEQUENCE/image/T.png``). ``path`` may be ``void_release`` (with ``density``),
one density folder, its ``data/`` folder or one sequence. Frame ids are ``SEQUENCE/T``, sorted.
The depth-scale check expects 0.2–120 m: the sequences are indoor and outdoor.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from ..errors import DepthFileError
from ..intrinsics import Intrinsics
from ..io import load_depth, load_labels, load_rgb
from ..validation import as_rgb
from .protocols import LazyFrames
from .registry import Frame, register_dataset

__all__ = ["open_void", "VOID_SCALE"]

#: Units per metre of VOID's depth PNGs.
VOID_SCALE = 256.0
#: Plausible median depth (metres) of VOID's indoor and outdoor sequences.
VOID_DEPTH_RANGE = (0.2, 120.0)
CAMERA_FILE = "K.txt"
FOLDERS = ("image", "sparse_depth", "ground_truth")


@register_dataset("void")
def open_void(
    path,
    split: Literal["train", "test"] | None = None,
    density: Literal[150, 500, 1500] | None = None,
    depth: Literal["ground_truth", "sparse_depth"] = "ground_truth",
) -> LazyFrames:
    """Frames of VOID (see the module doc for the layout).

    Parameters
    ----------
    path : ``void_release`` (with ``density``), ``void_NNNN``, its ``data/`` or one sequence.
    split : ``train`` or ``test``: the frames listed in ``{split}_image.txt``.
    density : 150, 500 or 1500 points: the sub-folder ``void_{density}`` of ``path``.
    depth : what the samplers other than ``given`` draw from.
    """
    root = Path(path)
    if density is not None:
        root = root / f"void_{density}"
    if not root.is_dir():
        raise DepthFileError(f"void path {root} is not a folder")
    sequences = _sequences(root)
    frames = {
        f"{seq.name}/{image.stem}": (seq, image.stem)
        for seq in sequences
        for image in sorted((seq / "image").glob("*.png"))
    }
    if split is not None:
        frames = _listed(root, split, frames)
    if not frames:
        raise DepthFileError(f"{root} holds no VOID frames (SEQUENCE/image/*.png)")
    for frame_id, (seq, stem) in frames.items():
        missing = [f for f in FOLDERS[1:] if not (seq / f / f"{stem}.png").is_file()]
        if missing:
            raise DepthFileError(f"VOID frame {frame_id} has no {missing[0]}/{stem}.png in {seq}")
    use_sparse = depth == "sparse_depth"

    def load(frame_id: str) -> Frame:
        seq, stem = frames[frame_id]
        sparse = _given_points(seq, stem)
        gt = _void_depth(seq / "ground_truth" / f"{stem}.png")
        rgb = as_rgb(load_rgb(seq / "image" / f"{stem}.png"), gt)
        if sparse.shape != gt.shape:
            raise DepthFileError(
                f"VOID frame {frame_id}: sparse depth {sparse.shape}, ground truth {gt.shape}"
            )
        h, w = gt.shape
        intrinsics = Intrinsics.from_file(seq / CAMERA_FILE).with_size(w, h)
        sampled = sparse if use_sparse else gt
        return Frame(frame_id, rgb, sampled, gt, intrinsics, extra={"sparse": sparse, "source": str(seq)})

    return LazyFrames(sorted(frames), load)


def _void_depth(path: Path) -> np.ndarray:
    return load_depth(path, VOID_SCALE, plausible=VOID_DEPTH_RANGE)


def _sequences(root: Path) -> list[Path]:
    """Sequence folders (``image/`` and ``K.txt``) at ``root``, in ``root/data`` or just below."""
    if (root / "image").is_dir():
        candidates = [root]
    else:
        base = root / "data" if (root / "data").is_dir() else root
        candidates = sorted(p for p in base.iterdir() if p.is_dir())
    sequences = [s for s in candidates if (s / "image").is_dir()]
    if not sequences:
        raise DepthFileError(
            f"no VOID sequences under {root}: expected data/SEQUENCE/image/*.png with K.txt "
            "(give void_release with density=150|500|1500, or a void_NNNN folder)"
        )
    for seq in sequences:
        if not (seq / CAMERA_FILE).is_file():
            raise DepthFileError(f"VOID sequence {seq} has no {CAMERA_FILE} (its camera matrix)")
    return sequences


def _listed(root: Path, split: str, frames: dict) -> dict:
    """The frames named in ``root/{split}_image.txt``, by the path's last three parts."""
    listing = root / f"{split}_image.txt"
    if not listing.is_file():
        raise DepthFileError(f"{root} has no {listing.name}; give the void_NNNN folder with split=")
    wanted = []
    for line in filter(None, (raw.strip() for raw in listing.read_text().splitlines())):
        parts = Path(line).parts
        if len(parts) < 3 or parts[-2] != "image":
            raise DepthFileError(f"{listing}: {line!r} is not a path ending SEQUENCE/image/T.png")
        wanted.append(f"{parts[-3]}/{Path(parts[-1]).stem}")
    absent = [w for w in wanted if w not in frames]
    if absent:
        raise DepthFileError(
            f"{listing} lists {len(absent)} frames that are not under {root} (e.g. {absent[0]!r})"
        )
    return {w: frames[w] for w in wanted}


def _given_points(seq: Path, stem: str) -> np.ndarray:
    sparse = _void_depth(seq / "sparse_depth" / f"{stem}.png")
    validity_file = seq / "validity_map" / f"{stem}.png"
    if validity_file.is_file():
        validity = load_labels(validity_file) > 0
        if validity.shape != sparse.shape or np.any((sparse > 0) & ~validity):
            raise DepthFileError(
                f"{seq}: sparse_depth/{stem}.png has points outside validity_map/{stem}.png; "
                "one of the two files is corrupt"
            )
    return sparse
