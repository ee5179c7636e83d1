"""``kitti-dc``: the KITTI depth completion benchmark (Uhrig et al. 2017), in its two layouts.

Depth maps are 16-bit PNGs, ``metres = value / 256``, 0 = no depth. Each frame has

- RGB: the rectified colour image of its camera (``image_02`` left, ``image_03`` right);
- its sparse points: ``velodyne_raw``, the raw Velodyne HDL-64 scan projected into the camera
  (``frame.extra["sparse"]``, what the ``given`` sampler takes: ``given:all=true`` is the
  benchmark's input);
- GT: ``groundtruth``, semi-dense (11 scans accumulated, checked against stereo): 0 where there is
  none, so the metrics count its valid pixels only;
- the depth to sample from (for samplers other than ``given``): ``groundtruth`` by default,
  ``depth=velodyne_raw`` for the LiDAR points themselves.

Layouts under ``path``:

- **drives** (``train``/``val``): ``DRIVE/proj_depth/{velodyne_raw,groundtruth}/image_0X/NNNNNNNNNN.png``,
  the images at ``DRIVE/image_0X/data/NNNNNNNNNN.png`` (the raw KITTI recording merged into the
  drive folder) or in the raw tree given as ``raw=`` (``RAW/DATE/DRIVE/image_0X/data/``), and the
  intrinsics from ``calib_cam_to_cam.txt`` (``P_rect_0X``, image size ``S_rect_0X``) in the drive
  folder, its parent, ``RAW/DATE/`` or ``path/DATE/``. ``path`` may be the benchmark's root (with
  ``split=train|val``), a split folder or one drive. Frames are full size (about 1242×375, by
  date); ``crop=true`` cuts the benchmark's 1216×352 (the bottom rows, centred:
  top = H − 352, left = ⌊(W − 1216)/2⌋), the intrinsics shifted with it.
- **selection** (``depth_selection/val_selection_cropped``, 1000 frames at 1216×352):
  ``image/``, ``velodyne_raw/``, ``groundtruth_depth/`` and ``intrinsics/`` (a 3×3 matrix per
  frame, for the crop), files named ``DRIVE_{image,velodyne_raw,groundtruth_depth}_NNNNNNNNNN_image_0X``.

Frame ids are ``DRIVE_NNNNNNNNNN_image_0X`` in both layouts (the same frame has the same id),
sorted. The depth-scale check expects outdoor depth (:data:`~geosparse.io.DEPTH_RANGES`).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import numpy as np

from ..errors import DepthFileError, IntrinsicsError
from ..intrinsics import Intrinsics
from ..io import load_depth, load_rgb
from ..validation import as_rgb
from .protocols import LazyFrames
from .registry import Frame, register_dataset

__all__ = ["open_kitti_dc", "read_cam_to_cam", "bottom_crop", "KITTI_SCALE", "KITTI_CROP"]

#: Units per metre of KITTI's depth PNGs.
KITTI_SCALE = 256.0
#: (width, height) of the benchmark's crop.
KITTI_CROP = (1216, 352)
CALIB_FILE = "calib_cam_to_cam.txt"
SELECTION_FOLDERS = ("image", "velodyne_raw", "groundtruth_depth", "intrinsics")
_SELECTION_NAME = re.compile(
    r"^(?P<drive>.+_sync)_(?P<kind>image|velodyne_raw|groundtruth_depth)_(?P<frame>\d+)_(?P<camera>image_0[23])$"
)
_DRIVE = re.compile(r"^(?P<date>\d{4}_\d\d_\d\d)_drive_\d+_sync$")


@register_dataset("kitti-dc")
def open_kitti_dc(
    path,
    split: Literal["train", "val"] | None = None,
    camera: Literal["image_02", "image_03"] = "image_02",
    raw: str | None = None,
    crop: bool = False,
    depth: Literal["groundtruth", "velodyne_raw"] = "groundtruth",
) -> LazyFrames:
    """Frames of KITTI depth completion (see the module doc for the layouts).

    Parameters
    ----------
    path : the benchmark's root, a split folder, one drive, or ``val_selection_cropped``.
    split : ``train`` or ``val``, the sub-folder of ``path`` (drives layout).
    camera : ``image_02`` (left) or ``image_03`` (right) (drives layout).
    raw : the raw KITTI tree holding ``DATE/DRIVE/image_0X/data`` and ``DATE/calib_cam_to_cam.txt``,
        when the images are not in the drive folders.
    crop : cut the benchmark's bottom-centred 1216×352 crop (drives layout; the selection is cropped).
    depth : what the samplers other than ``given`` draw from: ``groundtruth`` or ``velodyne_raw``.
    """
    root = Path(path)
    if split is not None:
        root = root / split
    if not root.is_dir():
        raise DepthFileError(f"kitti-dc path {root} is not a folder")
    selection = _selection_root(root)
    if selection is not None:
        loaders = _selection_frames(selection)
    else:
        loaders = _drive_frames(root, camera, None if raw is None else Path(raw), crop)
    use_lidar = depth == "velodyne_raw"

    def load(frame_id: str) -> Frame:
        rgb, lidar, gt, intrinsics, source = loaders[frame_id]()
        rgb = as_rgb(rgb, gt)
        for name, array in (("velodyne_raw", lidar), ("groundtruth", gt)):
            if array.shape != gt.shape or array.shape != rgb.shape[:2]:
                raise DepthFileError(f"frame {frame_id}: {name} is {array.shape}, the image {rgb.shape[:2]}")
        intrinsics.check_image(gt.shape)
        sampled = lidar if use_lidar else gt
        return Frame(frame_id, rgb, sampled, gt, intrinsics, extra={"sparse": lidar, "source": source})

    return LazyFrames(sorted(loaders), load)


def _kitti_depth(path: Path) -> np.ndarray:
    return load_depth(path, KITTI_SCALE, plausible="outdoor")


# ----------------------------------------------------------------------------- selection layout
def _selection_root(root: Path) -> Path | None:
    for candidate in (
        root,
        root / "val_selection_cropped",
        root / "depth_selection" / "val_selection_cropped",
    ):
        if all((candidate / sub).is_dir() for sub in ("image", "velodyne_raw", "intrinsics")):
            return candidate
    return None


def _selection_frames(root: Path) -> dict[str, Callable]:
    if not (root / "groundtruth_depth").is_dir():
        raise DepthFileError(
            f"{root} has no groundtruth_depth/ folder (the anonymous test set has no ground truth, "
            "so nothing can be evaluated on it); use val_selection_cropped or the val split"
        )
    found: dict[str, dict[str, Path]] = {}
    for sub in SELECTION_FOLDERS:
        suffix = ".txt" if sub == "intrinsics" else ".png"
        for file in (root / sub).glob(f"*{suffix}"):
            match = _SELECTION_NAME.match(file.stem)
            if match is None:
                raise DepthFileError(
                    f"{file}: not a KITTI selection name (DRIVE_image|velodyne_raw|groundtruth_depth_"
                    "NNNNNNNNNN_image_0X)"
                )
            frame_id = f"{match['drive']}_{match['frame']}_{match['camera']}"
            found.setdefault(frame_id, {})[sub] = file
    incomplete = sorted(f for f, files in found.items() if len(files) < len(SELECTION_FOLDERS))
    if incomplete:
        lacking = [s for s in SELECTION_FOLDERS if s not in found[incomplete[0]]]
        raise DepthFileError(
            f"{root}: {len(incomplete)} frames lack a file in one of {', '.join(SELECTION_FOLDERS)} "
            f"(e.g. {incomplete[0]!r} has none in {lacking[0]}/)"
        )
    if not found:
        raise DepthFileError(f"{root} holds no KITTI selection frames")

    def loader(files: dict[str, Path]) -> Callable:
        def load():
            gt = _kitti_depth(files["groundtruth_depth"])
            h, w = gt.shape
            intrinsics = Intrinsics.from_file(files["intrinsics"]).with_size(w, h)
            return load_rgb(files["image"]), _kitti_depth(files["velodyne_raw"]), gt, intrinsics, str(root)

        return load

    return {frame_id: loader(files) for frame_id, files in found.items()}


# ----------------------------------------------------------------------------- drives layout
def _drive_folders(root: Path, camera: str) -> list[Path]:
    """Folders with ``proj_depth/velodyne_raw/CAMERA``: ``root`` itself, or up to two levels below."""
    candidates = [root, *sorted(root.glob("*")), *sorted(root.glob("*/*"))]
    return [d for d in candidates if (d / "proj_depth" / "velodyne_raw" / camera).is_dir()]


def _drive_frames(root: Path, camera: str, raw: Path | None, crop: bool) -> dict[str, Callable]:
    drives = _drive_folders(root, camera)
    if not drives:
        raise DepthFileError(
            f"no KITTI depth completion drives under {root}: expected DRIVE/proj_depth/velodyne_raw/"
            f"{camera}/*.png (or the val_selection_cropped folders image/, velodyne_raw/, intrinsics/)"
        )
    loaders: dict[str, Callable] = {}
    for drive in drives:
        lidar_dir = drive / "proj_depth" / "velodyne_raw" / camera
        gt_dir = drive / "proj_depth" / "groundtruth" / camera
        images = _image_folder(drive, camera, raw, root)
        calib = _calib_file(drive, raw, root)
        for lidar in sorted(lidar_dir.glob("*.png")):
            frame_id = f"{drive.name}_{lidar.stem}_{camera}"
            gt, image = gt_dir / lidar.name, images / lidar.name
            for what, file in (("ground truth", gt), ("image", image)):
                if not file.is_file():
                    raise DepthFileError(
                        f"frame {frame_id} has no {what} {file}; give the folder of complete drives, "
                        "or the raw KITTI tree as raw=RAW (CLI: --dataset-option raw=RAW)"
                    )
            loaders[frame_id] = _drive_loader(image, lidar, gt, calib, camera, crop)
    return loaders


def _image_folder(drive: Path, camera: str, raw: Path | None, root: Path) -> Path:
    date = _date_of(drive)
    candidates = [drive / camera / "data"]
    if date is not None:
        candidates += [base / date / drive.name / camera / "data" for base in (raw, root) if base is not None]
    if raw is not None:
        candidates.append(raw / drive.name / camera / "data")
    found = next((c for c in candidates if c.is_dir()), None)
    if found is None:
        raise DepthFileError(
            f"no images for drive {drive.name}: looked in {', '.join(str(c) for c in candidates)}; "
            "give the raw KITTI tree as raw=RAW (CLI: --dataset-option raw=RAW)"
        )
    return found


def _calib_file(drive: Path, raw: Path | None, root: Path) -> Path:
    date = _date_of(drive)
    candidates = [drive / CALIB_FILE, drive.parent / CALIB_FILE]
    if date is not None:
        candidates += [base / date / CALIB_FILE for base in (raw, root) if base is not None]
    candidates.append(root / CALIB_FILE)
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        raise IntrinsicsError(
            f"no {CALIB_FILE} for drive {drive.name}: looked in "
            f"{', '.join(str(c) for c in dict.fromkeys(candidates))}; put the raw recording's calibration "
            "there or give the raw KITTI tree as raw=RAW"
        )
    return found


def _date_of(drive: Path) -> str | None:
    match = _DRIVE.match(drive.name)
    return None if match is None else match["date"]


def _drive_loader(image: Path, lidar: Path, gt: Path, calib: Path, camera: str, crop: bool) -> Callable:
    def load():
        rgb, sparse, truth = load_rgb(image), _kitti_depth(lidar), _kitti_depth(gt)
        intrinsics = read_cam_to_cam(calib, camera)
        intrinsics.check_image(truth.shape)
        if crop:
            (rgb, sparse, truth), intrinsics = bottom_crop((rgb, sparse, truth), intrinsics)
        return rgb, sparse, truth, intrinsics, str(lidar.parents[3])

    return load


def read_cam_to_cam(path, camera: str = "image_02") -> Intrinsics:
    """The rectified intrinsics of ``camera`` (``image_00`` … ``image_03``) from a KITTI
    ``calib_cam_to_cam.txt``: fx, fy, cx, cy of ``P_rect_0X`` and the size ``S_rect_0X``."""
    path = Path(path)
    index = camera[-2:]
    values: dict[str, np.ndarray] = {}
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise DepthFileError(f"cannot read {path}: {exc}") from None
    for line in lines:
        key, colon, rest = line.partition(":")
        if colon and key.strip() in (f"P_rect_{index}", f"S_rect_{index}"):
            try:
                values[key.strip()] = np.array(rest.split(), dtype=np.float64)
            except ValueError:
                raise IntrinsicsError(f"{path}: {key.strip()} is not a list of numbers") from None
    projection, size = values.get(f"P_rect_{index}"), values.get(f"S_rect_{index}")
    if projection is None or projection.size != 12 or size is None or size.size != 2:
        raise IntrinsicsError(
            f"{path} lacks P_rect_{index} (12 numbers) or S_rect_{index} (width height); "
            "is it KITTI's calib_cam_to_cam.txt?"
        )
    p = projection.reshape(3, 4)
    return Intrinsics(p[0, 0], p[1, 1], p[0, 2], p[1, 2], round(size[0]), round(size[1]))


def bottom_crop(arrays, intrinsics: Intrinsics, size: tuple[int, int] = KITTI_CROP):
    """The benchmark's crop of (H, W, ...) ``arrays``: ``size`` = (width, height) at the bottom,
    centred (top = H − height, left = ⌊(W − width)/2⌋), and the intrinsics of the crop."""
    width, height = size
    h, w = arrays[0].shape[:2]
    if h < height or w < width:
        raise DepthFileError(f"a {w}x{h} frame is smaller than the {width}x{height} crop")
    top, left = h - height, (w - width) // 2
    cropped = [np.ascontiguousarray(a[top : top + height, left : left + width]) for a in arrays]
    return cropped, intrinsics.cropped(left, top, width, height)
