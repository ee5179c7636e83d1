"""Reading and writing depth maps, images and sparse samples.

Depth in memory is always float32 metres with 0 = missing. On disk:

- 16-bit PNG: integer units, ``metres = value / scale`` (1000 for millimetres, 5000 for TUM).
- ``.npy``: float metres (integer arrays are divided by ``scale``). Float data is metres
  already: a ``scale`` given for it raises, it is never applied.
- NYU raw Kinect ``.pgm``: 16-bit values stored little-endian despite the PGM header,
  2047 = no measurement, ``metres = 351.3 / (1092.5 − value)`` (docs/method.md, Data); takes no ``scale``.

Readers refuse images and arrays of more than :func:`max_pixels` pixels before decoding them
(a header can claim 30000×30000 in a few bytes); the environment variable
``GEOSPARSE_MAX_PIXELS`` raises the limit (0: none) and, for images, Pillow's own limit with it.

Writers go through :func:`atomic_write`, so a failed run never leaves a half-written file.
"""

from __future__ import annotations

import contextlib
import math
import os
import stat
import tempfile
import warnings
from pathlib import Path

import numpy as np
from PIL import Image

from .errors import ConfigError, DepthFileError, InvalidDepthError, Remedy
from .validation import as_depth

__all__ = [
    "load_depth",
    "takes_scale",
    "load_rgb",
    "load_nyu_raw_pgm",
    "load_labels",
    "save_depth",
    "atomic_write",
    "check_input_file",
    "max_pixels",
    "DepthScaleWarning",
    "depth_range",
    "DEPTH_RANGES",
    "PNG_DEFAULT_SCALE",
    "MAX_PIXELS_VARIABLE",
]

#: Units per metre assumed for 16-bit depth PNGs unless told otherwise (millimetres).
PNG_DEFAULT_SCALE = 1000.0
#: Plausible median depth (metres) of a frame by kind of sensor; outside it a loaded depth file
#: probably has the wrong scale. ``indoor``: RGB-D cameras (Kinect, RealSense, ...); ``outdoor``:
#: driving LiDAR and stereo (KITTI's median is 10–30 m, its LiDAR reaches about 120 m).
DEPTH_RANGES: dict[str, tuple[float, float]] = {"indoor": (0.2, 10.0), "outdoor": (0.5, 120.0)}
#: The range assumed unless a reader or the user says otherwise.
PLAUSIBLE_MEDIAN_M = DEPTH_RANGES["indoor"]
NYU_RAW_INVALID = 2047
#: Environment variable with the largest number of pixels a reader accepts (0 = no limit).
MAX_PIXELS_VARIABLE = "GEOSPARSE_MAX_PIXELS"
#: The limit without that variable: Pillow's decompression-bomb limit, about 89 megapixels.
DEFAULT_MAX_PIXELS = Image.MAX_IMAGE_PIXELS or 89_478_485
_UMASK = os.umask(0)
os.umask(_UMASK)


class DepthScaleWarning(UserWarning):
    """A depth image whose values look like the wrong unit scale."""


def _fail(path: Path, why: str) -> DepthFileError:
    return DepthFileError(f"cannot read {path}: {why}")


def depth_range(spec="indoor") -> tuple[float, float]:
    """The plausible median depth (low, high) in metres of ``spec``: a name of
    :data:`DEPTH_RANGES` (``indoor``, ``outdoor``), ``"LO:HI"`` metres, or a pair of numbers."""
    if isinstance(spec, str) and spec.strip().lower() in DEPTH_RANGES:
        return DEPTH_RANGES[spec.strip().lower()]
    try:
        low, high = (float(v) for v in (spec.split(":") if isinstance(spec, str) else spec))
    except (TypeError, ValueError):
        low = high = math.nan
    if not (0 <= low < high < math.inf):
        raise ConfigError(
            f"depth range {spec!r} must be {' or '.join(DEPTH_RANGES)} or LO:HI metres with "
            "0 <= LO < HI (e.g. 1:80)"
        )
    return low, high


def load_depth(
    path, scale: float | None = None, *, allow_nonfinite: bool = False, plausible="indoor"
) -> np.ndarray:
    """Load a depth map as (H, W) float32 metres, 0 = missing.

    Parameters
    ----------
    path : ``.png`` (16-bit), ``.npy`` or NYU raw ``.pgm``.
    scale : units per metre of integer data, 16-bit PNG or integer ``.npy`` (default 1000,
        i.e. millimetres). Float ``.npy`` data is metres and a ``.pgm`` has a fixed
        conversion: giving a scale for them raises :class:`InvalidDepthError`.
    allow_nonfinite : treat NaN/inf in ``.npy`` files as missing instead of raising.
    plausible : the median depth expected of the sensor (:func:`depth_range`: ``indoor``,
        ``outdoor``, ``"LO:HI"`` metres); a file of any format whose median falls outside it
        warns (:class:`DepthScaleWarning`: probably the wrong scale, or a float ``.npy`` in
        millimetres).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> import numpy as np
    >>> from geosparse.io import load_depth
    >>> path = Path(tempfile.mkdtemp()) / "depth.npy"
    >>> np.save(path, np.array([[1500, 0], [2000, 2500]], np.uint16))  # integer millimetres
    >>> load_depth(path)
    array([[1.5, 0. ],
           [2. , 2.5]], dtype=float32)
    """
    plausible = depth_range(plausible)
    path = check_input_file(path, "depth file")
    suffix = path.suffix.lower()
    units = f"with scale {PNG_DEFAULT_SCALE if scale is None else scale:g} units/m"
    if suffix == ".npy":
        depth = _load_npy(path, scale)
        if np.issubdtype(depth.dtype, np.floating) and not takes_scale(path):
            units = "read as metres (a float .npy)"
    elif suffix == ".pgm":
        if scale is not None:
            raise _scale_error(path, "an NYU raw .pgm, whose conversion to metres is fixed")
        depth = load_nyu_raw_pgm(path)
        units = "from the NYU raw conversion"
    else:
        depth = _load_png_depth(path, PNG_DEFAULT_SCALE if scale is None else scale)
    depth = as_depth(depth, allow_nonfinite=allow_nonfinite, name=f"depth in {path}")
    _warn_if_implausible(depth, path, units, plausible)  # every format: float .npy in mm too
    return depth


def takes_scale(path) -> bool:
    """Whether :func:`load_depth` reads ``path`` as integer units, to which a ``scale`` applies
    (a 16-bit PNG, an integer ``.npy``), rather than as metres (a float ``.npy``) or with a fixed
    conversion (a ``.pgm``). Only a ``.npy`` header is read; a bad file raises as in ``load_depth``."""
    path = check_input_file(path, "depth file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        mapped = _map_npy(path)
        try:
            return bool(np.issubdtype(mapped.dtype, np.integer))
        finally:
            del mapped
    return suffix != ".pgm"


def _scale_error(path: Path, what: str) -> InvalidDepthError:
    return InvalidDepthError(
        f"{path} is {what}; a depth scale applies only to integer depth (16-bit PNG, integer "
        ".npy), so leave out the scale",
        remedies=(Remedy("leave out the scale", "scale", "leave out {flag}"),),
    )


def check_input_file(path, what: str = "file") -> Path:
    """``path`` as a :class:`Path` if it names a readable regular file, else :class:`DepthFileError`
    saying what it is instead (missing, a folder, a device or pipe, a broken link)."""
    path = Path(path)
    if not os.path.lexists(path):
        raise DepthFileError(f"{what} {path} does not exist")
    if path.is_dir():
        raise DepthFileError(f"{what} {path} is a folder; give the file itself")
    if not path.exists():
        raise DepthFileError(f"{what} {path} is a symbolic link to a missing file")
    if not stat.S_ISREG(path.stat().st_mode):
        raise DepthFileError(f"{what} {path} is not a regular file (a device such as /dev/null, or a pipe)")
    return path


def max_pixels() -> int | None:
    """The most pixels (H·W) a reader accepts: ``$GEOSPARSE_MAX_PIXELS`` (0 = no limit) or
    :data:`DEFAULT_MAX_PIXELS`; None for no limit."""
    text = os.environ.get(MAX_PIXELS_VARIABLE, "").strip()
    if not text:
        return DEFAULT_MAX_PIXELS
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise ConfigError(f"{MAX_PIXELS_VARIABLE}={text!r} must be a number of pixels (0 for no limit)")
    return value or None


def _check_pixels(path: Path, width: int, height: int) -> None:
    limit = max_pixels()
    if limit is not None and width * height > limit:
        raise _fail(
            path,
            f"it claims {width}x{height} = {width * height} pixels, more than the limit of {limit} "
            f"(a corrupt or hostile header?); to read larger frames set {MAX_PIXELS_VARIABLE}=N "
            "(pixels, 0 for no limit)",
        )


@contextlib.contextmanager
def _open_image(path: Path):
    """The opened PIL image of ``path``, its size checked before any pixel is decoded."""
    limit = max_pixels()
    if os.environ.get(MAX_PIXELS_VARIABLE, "").strip():  # the user's limit replaces Pillow's
        Image.MAX_IMAGE_PIXELS = limit
    try:
        with warnings.catch_warnings():
            # Pillow warns above its limit (the check below then refuses, naming the size) and
            # refuses by itself above twice its limit
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            img = Image.open(path)
    except Image.DecompressionBombError as exc:
        raise _fail(
            path,
            f"its header claims more than twice the limit of {limit} pixels ({exc}); to read larger "
            f"frames set {MAX_PIXELS_VARIABLE}=N (pixels, 0 for no limit)",
        ) from None
    except Exception as exc:  # Pillow raises many types on corrupt headers
        raise _fail(path, f"not a readable image ({type(exc).__name__}: {exc})") from None
    with img:
        _check_pixels(path, *img.size)
        yield img


def _decode(img: Image.Image, path: Path, convert: str | None = None) -> np.ndarray:
    try:
        img.load()
        return np.array(img.convert(convert) if convert else img)
    except Exception as exc:  # Pillow's decoders raise many types on corrupt data
        raise _fail(path, f"not a readable image ({type(exc).__name__}: {exc})") from None


def _load_npy(path: Path, scale: float | None) -> np.ndarray:
    arr = _read_npy(path)
    if arr.ndim == 3 and 1 in (arr.shape[0], arr.shape[2]):  # (1, H, W) or (H, W, 1)
        arr = arr.reshape(arr.shape[1:] if arr.shape[0] == 1 else arr.shape[:2])
    if np.issubdtype(arr.dtype, np.integer):
        if scale is not None and not (scale > 0 and np.isfinite(scale)):
            raise InvalidDepthError(f"depth scale must be positive units per metre, got {scale}")
        arr = arr.astype(np.float32) / np.float32(PNG_DEFAULT_SCALE if scale is None else scale)
    elif scale is not None and np.issubdtype(arr.dtype, np.floating):
        raise _scale_error(path, f"float depth ({arr.dtype}), which is metres already")
    return arr


def _map_npy(path: Path) -> np.ndarray:
    """The memory-mapped array of a ``.npy`` file (its header read, no data)."""
    try:
        mapped = np.load(path, mmap_mode="r", allow_pickle=False)
    except Exception as exc:  # numpy raises many types on a corrupt header
        raise _fail(path, f"not a complete .npy array ({type(exc).__name__}: {exc})") from None
    if not isinstance(mapped, np.ndarray):
        raise _fail(path, "not a .npy array (an .npz archive?)")
    return mapped


def _read_npy(path: Path) -> np.ndarray:
    """The array of a ``.npy`` file; its header is checked before the data is read."""
    mapped = _map_npy(path)
    if mapped.ndim >= 2:
        _check_pixels(path, int(np.prod(mapped.shape[1:])), int(mapped.shape[0]))
    try:
        return np.array(mapped)
    except Exception as exc:
        raise _fail(path, f"not a complete .npy array ({type(exc).__name__}: {exc})") from None
    finally:
        del mapped


def _load_png_depth(path: Path, scale: float) -> np.ndarray:
    if not (scale > 0 and np.isfinite(scale)):
        raise InvalidDepthError(f"depth scale must be positive units per metre, got {scale}")
    with _open_image(path) as img:
        arr = _decode(img, path)
    if arr.ndim != 2:
        raise _fail(path, f"a depth image must have one channel, this one has shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer) or arr.dtype.itemsize < 2:
        raise _fail(path, f"a depth PNG must hold 16-bit integers, this one is {arr.dtype}")
    return arr.astype(np.float32) / np.float32(scale)


#: What to check when a depth file's median looks wrong, by how it was read.
_SCALE_ADVICE = {
    "read as metres (a float .npy)": "a float .npy must hold metres: divide millimetres by 1000 "
    "before saving it, or save integer millimetres and give --depth-scale",
    "from the NYU raw conversion": "is it an NYU raw Kinect frame?",
}


def _warn_if_implausible(
    depth: np.ndarray, path: Path, units: str, plausible: tuple[float, float] = PLAUSIBLE_MEDIAN_M
) -> None:
    """Warn (:class:`DepthScaleWarning`) when the median valid depth of a loaded file lies
    outside ``plausible`` (metres): whatever the format, the units are probably wrong.

    ``units`` says how the file's values became metres (``"with scale 1000 units/m"``,
    ``"read as metres (a float .npy)"``); the advice follows from it.
    """
    valid = depth[depth > 0]
    if valid.size == 0:
        return
    median = float(np.median(valid))
    lo, hi = plausible
    if not lo <= median <= hi:
        advice = _SCALE_ADVICE.get(
            units, "check --depth-scale (1000 for millimetres, 5000 for TUM, 256 for KITTI)"
        )
        warnings.warn(
            f"{path}: median depth {median:.3g} m {units} looks wrong for a sensor of {lo:g}-{hi:g} m; "
            f"{advice}, or give the range: --depth-range outdoor (0.5-120 m) or LO:HI",
            DepthScaleWarning,
            stacklevel=3,
        )


def load_nyu_raw_pgm(path) -> np.ndarray:
    """Read a raw NYU Depth v2 Kinect frame (``d-*.pgm``) as float32 metres, 0 = missing."""
    path = check_input_file(path, "depth file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise _fail(path, str(exc)) from None
    width, height, maxval, offset = _parse_pgm_header(data, path)
    _check_pixels(path, width, height)
    count = width * height
    if maxval < 256 or len(data) - offset < 2 * count:
        raise _fail(path, f"truncated or not 16-bit: {len(data) - offset} data bytes for {width}x{height}")
    raw = np.frombuffer(data, dtype="<u2", count=count, offset=offset).reshape(height, width)
    depth = np.zeros(raw.shape, dtype=np.float32)
    ok = (raw < NYU_RAW_INVALID) & (raw < 1092)
    depth[ok] = (351.3 / (1092.5 - raw[ok].astype(np.float64))).astype(np.float32)
    return depth


def _parse_pgm_header(data: bytes, path: Path) -> tuple[int, int, int, int]:
    if not data.startswith(b"P5"):
        raise _fail(path, "not a binary PGM (P5) file")
    fields: list[int] = []
    pos = 2
    while len(fields) < 3:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if data[pos : pos + 1] == b"#":
            pos = data.find(b"\n", pos) + 1 or len(data)
            continue
        start = pos
        while pos < len(data) and data[pos : pos + 1].isdigit():
            pos += 1
        if start == pos or pos - start > 9:  # no digits, or a size no frame has
            raise _fail(path, "malformed PGM header")
        fields.append(int(data[start:pos]))
    return fields[0], fields[1], fields[2], pos + 1


def load_rgb(path) -> np.ndarray:
    """Load a colour image as (H, W, 3) uint8."""
    path = check_input_file(path, "image file")
    with _open_image(path) as img:
        return _decode(img, path, "RGB")


def load_labels(path) -> np.ndarray:
    """Load a semantic label map as (H, W) int64 class ids: ``.npy`` of integers or an 8/16-bit
    single-channel ``.png``."""
    path = check_input_file(path, "label file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        labels = _read_npy(path)
    elif suffix == ".png":
        with _open_image(path) as img:
            labels = _decode(img, path)
    else:
        raise _fail(path, "labels must be a .npy or single-channel .png file")
    if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
        raise _fail(path, f"a label map must be (H, W) integers, got {labels.dtype} {labels.shape}")
    return labels.astype(np.int64)


@contextlib.contextmanager
def atomic_write(path, suffix: str | None = None):
    """Yield a temporary path beside ``path``; move it to ``path`` only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def save_depth(path, depth: np.ndarray, scale: float = PNG_DEFAULT_SCALE) -> None:
    """Write a depth map (float metres, 0 = missing) as ``.npy`` or 16-bit ``.png``.

    PNG values are ``round(metres · scale)``; depths that do not fit in 16 bits raise
    rather than wrap around.
    """
    path = Path(path)
    depth = as_depth(depth)
    suffix = path.suffix.lower()
    if suffix not in (".npy", ".png"):
        raise DepthFileError(f"cannot write {path}: use a .npy or .png file name")
    with atomic_write(path) as tmp:
        if suffix == ".npy":
            with open(tmp, "wb") as fh:
                np.save(fh, depth)
        else:
            units = np.round(depth.astype(np.float64) * scale)
            if units.max(initial=0) > 65535:
                raise InvalidDepthError(
                    f"depth up to {float(depth.max()):.3g} m does not fit a 16-bit PNG at scale "
                    f"{scale:g}; write .npy or use a smaller scale"
                )
            Image.fromarray(units.astype(np.uint16)).save(tmp, format="PNG")
