"""Pinhole camera intrinsics.

Pixel coordinates are zero-based: the centre of the top-left pixel is (u, v) = (0, 0), u to
the right (columns), v down (rows). Focal lengths and principal point are in pixels.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .errors import DepthFileError, IntrinsicsError, Remedy, UnknownNameError

__all__ = ["Intrinsics", "IntrinsicsLike", "PRESETS"]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.

    ``width`` and ``height`` (pixels) are optional; when given, images used with these
    intrinsics must have that size.

    Examples
    --------
    >>> from geosparse import Intrinsics
    >>> Intrinsics.parse("525,525,319.5,239.5")
    Intrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=None, height=None)
    >>> Intrinsics.preset("tum").width
    640
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int | None = None
    height: int | None = None

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise IntrinsicsError(f"intrinsics {name}={value!r} is not a number") from None
            if not math.isfinite(value):
                raise IntrinsicsError(f"intrinsics {name}={value} is not finite; give finite pixel values")
            object.__setattr__(self, name, value)
        if self.fx <= 0 or self.fy <= 0:
            raise IntrinsicsError(f"focal lengths must be positive pixels, got fx={self.fx}, fy={self.fy}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if value is None:
                continue
            if int(value) != value or value <= 0:
                raise IntrinsicsError(f"intrinsics {name}={value!r} must be a positive integer")
            object.__setattr__(self, name, int(value))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def preset(cls, name: str) -> Intrinsics:
        """Intrinsics of a known camera by name (see :data:`PRESETS`)."""
        key = name.strip().lower()
        if key not in PRESETS:
            raise UnknownNameError(
                f"unknown intrinsics preset {name!r}; choose one of {', '.join(sorted(PRESETS))}"
            )
        return PRESETS[key]

    @classmethod
    def from_matrix(
        cls, matrix: ArrayLike, width: int | None = None, height: int | None = None
    ) -> Intrinsics:
        """From a 3×3 camera matrix (array-like)."""
        k = np.asarray(matrix, dtype=np.float64)
        if k.shape != (3, 3):
            raise IntrinsicsError(f"camera matrix must be 3x3, got shape {k.shape}")
        if not np.allclose([k[0, 1], k[1, 0], k[2, 0], k[2, 1]], 0.0) or not np.isclose(k[2, 2], 1.0):
            raise IntrinsicsError("camera matrix must have the form [[fx,0,cx],[0,fy,cy],[0,0,1]] (no skew)")
        return cls(k[0, 0], k[1, 1], k[0, 2], k[1, 2], width, height)

    @classmethod
    def _from_numbers(cls, values) -> Intrinsics:
        """From ``(fx, fy, cx, cy)``, ``(fx, fy, cx, cy, width, height)`` or a 3×3 matrix."""
        try:
            arr = np.asarray(values, dtype=np.float64)
        except (TypeError, ValueError):
            raise IntrinsicsError(f"intrinsics {values!r} contains a value that is not a number") from None
        if arr.shape == (3, 3):
            return cls.from_matrix(arr)
        if arr.shape not in ((4,), (6,)):
            raise IntrinsicsError(
                f"intrinsics of shape {arr.shape} must be (fx, fy, cx, cy), (fx, fy, cx, cy, width, height) "
                "or a 3x3 camera matrix"
            )
        size = [None, None]
        if arr.size == 6:
            if not all(np.isfinite(v) and v == int(v) and v > 0 for v in arr[4:]):
                raise IntrinsicsError(f"intrinsics width and height must be positive integers, got {arr[4:]}")
            size = [int(v) for v in arr[4:]]
        return cls(*(float(v) for v in arr[:4]), *size)

    @classmethod
    def from_string(cls, text: str) -> Intrinsics:
        """Parse ``"fx,fy,cx,cy"`` (optionally ``",width,height"``)."""
        parts = [p.strip() for p in text.split(",")]
        if len(parts) not in (4, 6):
            raise IntrinsicsError(f"intrinsics {text!r} must be 'fx,fy,cx,cy' or 'fx,fy,cx,cy,width,height'")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise IntrinsicsError(f"intrinsics {text!r} contains a value that is not a number") from None
        size = [int(v) for v in values[4:]] if len(values) == 6 else [None, None]
        return cls(*values[:4], *size)

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> Intrinsics:
        """Read a 3×3 matrix text file (Marigold-DC layout) or an Open3D camera JSON.

        Open3D's ``PinholeCameraIntrinsic`` JSON has ``width``, ``height`` and
        ``intrinsic_matrix``, a 3×3 matrix stored column-major as 9 numbers.
        """
        path = Path(path)
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise DepthFileError(f"cannot read intrinsics file {path}: {exc}") from None
        if path.suffix.lower() == ".json" or text.lstrip().startswith("{"):
            return cls._from_open3d_json(text, path)
        try:
            values = np.array(text.replace(",", " ").split(), dtype=np.float64)
        except ValueError:
            raise IntrinsicsError(f"{path} is not a 3x3 matrix of numbers") from None
        if values.size != 9:
            raise IntrinsicsError(f"{path} holds {values.size} numbers; a 3x3 camera matrix has 9")
        return cls.from_matrix(values.reshape(3, 3))

    @classmethod
    def _from_open3d_json(cls, text: str, path: Path) -> Intrinsics:
        try:
            data = json.loads(text)
            matrix = np.asarray(data["intrinsic_matrix"], dtype=np.float64).reshape(3, 3).T
        except (ValueError, KeyError, TypeError) as exc:
            raise IntrinsicsError(
                f"{path} is not an Open3D camera JSON with 'intrinsic_matrix' ({exc})"
            ) from None
        return cls.from_matrix(matrix, data.get("width"), data.get("height"))

    @classmethod
    def parse(cls, spec: IntrinsicsLike) -> Intrinsics:
        """Accept an :class:`Intrinsics`, a preset name, a file path, ``"fx,fy,cx,cy"``, a tuple,
        list or array of ``(fx, fy, cx, cy)`` (or ``(fx, fy, cx, cy, width, height)``), or a 3×3
        camera matrix."""
        if isinstance(spec, Intrinsics):
            return spec
        if isinstance(spec, (tuple, list, np.ndarray)):
            return cls._from_numbers(spec)
        text = str(spec).strip()
        if text.lower() in PRESETS:
            return PRESETS[text.lower()]
        exists = os.path.exists(text)  # False, not an error, for a name too long for a path
        if "," in text and not exists:
            return cls.from_string(text)
        if exists:
            return cls.from_file(text)
        raise IntrinsicsError(
            f"intrinsics {text!r} is neither a preset ({', '.join(sorted(PRESETS))}), "
            "an existing file, nor 'fx,fy,cx,cy'"
        )

    # ------------------------------------------------------------------ derived
    @property
    def matrix(self) -> np.ndarray:
        """The 3×3 camera matrix, float64."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, sx: float, sy: float | None = None, *, centre_aligned: bool = True) -> Intrinsics:
        """Intrinsics of the image resized by factors ``sx`` (width) and ``sy`` (height).

        With ``centre_aligned`` (default) pixel centres map as ``(u + 0.5)·s − 0.5``, which is
        what area/bilinear resizing does, so ``cx' = (cx + 0.5)·sx − 0.5``. With
        ``centre_aligned=False`` the principal point is simply multiplied (``cx' = cx·sx``),
        the convention of Marigold-DC's NYU protocol.
        """
        sy = sx if sy is None else sy
        if not (sx > 0 and sy > 0):
            raise IntrinsicsError(f"scale factors must be positive, got {sx}, {sy}")
        width = None if self.width is None else round(self.width * sx)
        height = None if self.height is None else round(self.height * sy)
        half = 0.5 if centre_aligned else 0.0
        return Intrinsics(
            self.fx * sx,
            self.fy * sy,
            (self.cx + half) * sx - half,
            (self.cy + half) * sy - half,
            width,
            height,
        )

    def resized(self, width: int, height: int, *, centre_aligned: bool = True) -> Intrinsics:
        """Intrinsics of the image resized to ``width`` × ``height`` (needs a known size)."""
        if self.width is None or self.height is None:
            raise IntrinsicsError("resized() needs intrinsics with width and height; use scaled()")
        scaled = self.scaled(width / self.width, height / self.height, centre_aligned=centre_aligned)
        return scaled.with_size(width, height)

    def cropped(self, left: int, top: int, width: int | None = None, height: int | None = None) -> Intrinsics:
        """Intrinsics of the crop whose top-left pixel is (column ``left``, row ``top``)."""
        return replace(self, cx=self.cx - left, cy=self.cy - top, width=width, height=height)

    def with_size(self, width: int, height: int) -> Intrinsics:
        return replace(self, width=width, height=height)

    def check_image(self, shape: tuple[int, ...]) -> None:
        """Raise :class:`IntrinsicsError` if an image of ``shape`` (H, W, ...) does not fit."""
        h, w = shape[:2]
        if (self.width is not None and self.width != w) or (self.height is not None and self.height != h):
            fix = "use Intrinsics.scaled()/cropped() or intrinsics without a size"
            raise IntrinsicsError(
                f"intrinsics are for {self.width}x{self.height} images but the image is {w}x{h}; {fix}",
                remedies=(
                    Remedy(
                        fix, "intrinsics", f"give {{flag}} of a {w}x{h} camera, or fx,fy,cx,cy without a size"
                    ),
                ),
            )

    def __str__(self) -> str:
        size = f", {self.width}x{self.height}" if self.width else ""
        return f"fx={self.fx:g}, fy={self.fy:g}, cx={self.cx:g}, cy={self.cy:g}{size}"


_NYU_COLOUR = Intrinsics(518.857901, 519.469611, 325.582449, 253.736166, 640, 480)
_NYU_DEPTH = Intrinsics(582.624482, 582.691033, 313.044759, 238.443896, 640, 480)
_PRIMESENSE = Intrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)

#: Known cameras. ``nyu-crop`` is the Marigold-DC NYU protocol: the colour camera resized
#: to 320×240 (focal and principal point halved, as their code does) and centre-cropped to
#: 304×228 (cx − 8, cy − 6).
PRESETS: dict[str, Intrinsics] = {
    "nyu": _NYU_COLOUR,
    "nyu-depth": _NYU_DEPTH,
    "nyu-crop": Intrinsics(
        _NYU_COLOUR.fx / 2, _NYU_COLOUR.fy / 2, _NYU_COLOUR.cx / 2 - 8, _NYU_COLOUR.cy / 2 - 6, 304, 228
    ),
    "tum": _PRIMESENSE,
    "primesense": _PRIMESENSE,
    "kinect": _PRIMESENSE,
}


#: What :meth:`Intrinsics.parse` (and every function taking ``intrinsics``) accepts: an
#: :class:`Intrinsics`, a preset name or ``"fx,fy,cx,cy"``, a file path, four (or six) numbers,
#: or a 3×3 camera matrix.
IntrinsicsLike = Intrinsics | str | os.PathLike | ArrayLike
