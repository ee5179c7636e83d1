"""The ``synthetic`` dataset: procedural rooms with exact truth and a simulated Kinect.

``open_dataset("synthetic", frames=24, seed=0, protocol="gt")`` needs no files. Frame i is
the scene :func:`~geosparse.scenes.generate_scene` builds from a seed derived from
(``seed``, i), so a frame does not depend on how many frames the dataset has.

Protocols
---------
``gt``: sample from the true depth and evaluate on it (the paper's setting).
``sensor``: sample from the raw depth of :class:`~geosparse.scenes.StructuredLightSensor`
(holes, noise, quantisation), evaluate on the true depth (the realistic setting).

``Frame.gt`` is the true depth, ``Frame.labels`` the semantic classes
(:data:`~geosparse.scenes.LABEL_NAMES`), ``Frame.extra`` holds ``normals`` (true,
(H, W, 3) float32), ``material`` ((H, W) uint8, :data:`~geosparse.scenes.MATERIAL_NAMES`),
``raw`` (the simulated sensor depth, both protocols), ``protocol`` and ``scene_seed``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..compat import Unpack
from ..errors import ConfigError
from ..limits import MAX_GENERATED_FRAMES, MAX_RENDER_SIDE, check_count
from ..scenes.room import generate_scene
from ..scenes.sensor import StructuredLightSensor
from ..validation import check_seed
from .registry import Frame, register_dataset

__all__ = ["SyntheticDataset", "PROTOCOLS"]

PROTOCOLS = ("gt", "sensor")


@dataclass(frozen=True)
class SyntheticDataset(Sequence):
    """``frames`` synthetic frames of ``width`` × ``height`` under ``protocol``."""

    frames: int = 24
    seed: int = 0
    protocol: str = "gt"
    width: int = 640
    height: int = 480
    sensor: StructuredLightSensor = field(default_factory=StructuredLightSensor)

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise ConfigError(
                f"synthetic protocol must be one of {', '.join(PROTOCOLS)}, got {self.protocol!r}"
            )
        object.__setattr__(
            self, "frames", check_count(self.frames, "synthetic frames", 1, MAX_GENERATED_FRAMES)
        )
        for name in ("width", "height"):  # frozen: the checked Python ints replace what was given
            object.__setattr__(
                self, name, check_count(getattr(self, name), f"synthetic {name}", 1, MAX_RENDER_SIDE)
            )
        check_seed(self.seed)
        if self.width < 16 or self.height < 16:
            raise ConfigError(
                f"synthetic frames must be at least 16x16 pixels, got {self.width}x{self.height}"
            )

    def __len__(self) -> int:
        return int(self.frames)

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        i = int(index)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"frame {index} out of range for {len(self)} synthetic frames")
        return self._frame(i)

    @property
    def ids(self) -> list[str]:
        """Frame ids in order, without generating the frames."""
        return [self.frame_id(i) for i in range(len(self))]

    def frame_id(self, index: int) -> str:
        return f"synthetic-{int(self.seed)}-{index:04d}"

    def scene_seed(self, index: int) -> int:
        """The :func:`generate_scene` seed of frame ``index`` (independent of ``frames``)."""
        return int(np.random.SeedSequence([int(self.seed), index]).generate_state(1)[0])

    def scene(self, index: int, *, width: int | None = None, height: int | None = None):
        """The :class:`~geosparse.scenes.Scene` of frame ``index`` and its simulated raw depth.

        ``width``/``height`` render the same room at another size (the layout depends on the
        seed only); the sensor's random draws then differ in detail.
        """
        scene_seed = self.scene_seed(index)
        scene = generate_scene(scene_seed, width=int(width or self.width), height=int(height or self.height))
        return scene, self.sensor.simulate(scene, np.random.default_rng([scene_seed, 1]))

    @lru_cache(maxsize=4)  # noqa: B019 - frozen, hashable instances; a few frames of reuse
    def _frame(self, index: int) -> Frame:
        scene, raw = self.scene(index)
        scene_seed = scene.seed
        return Frame(
            id=self.frame_id(index),
            rgb=scene.rgb,
            depth=raw if self.protocol == "sensor" else scene.depth,
            gt=scene.depth,
            intrinsics=scene.intrinsics,
            labels=scene.labels,
            extra={
                "normals": scene.normals,
                "material": scene.material,
                "raw": raw,
                "protocol": self.protocol,
                "scene_seed": scene_seed,
            },
        )


@register_dataset("synthetic")
def open_synthetic(
    frames: int = 24,
    seed: int = 0,
    protocol: str = "gt",
    width: int = 640,
    height: int = 480,
    **sensor_options: Unpack[StructuredLightSensor],
) -> SyntheticDataset:
    """Factory for ``open_dataset("synthetic", ...)``; extra options go to
    :class:`~geosparse.scenes.StructuredLightSensor` (e.g. ``dark_return_prob=0.1``)."""
    return SyntheticDataset(
        int(frames),
        int(seed),
        str(protocol),
        int(width),
        int(height),
        StructuredLightSensor.from_options(**sensor_options),
    )
