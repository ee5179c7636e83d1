"""The ``learned`` backend: the project's own depth-completion network (:mod:`geosparse.learn`).

Spec: ``learned`` (the shipped model, trained on synthetic rooms) or
``learned:checkpoint=PATH,device=cpu|cuda,threads=N,downscale=F`` with a checkpoint written by
``geosparse train`` (``best.safetensors`` or ``last.safetensors``). Needs the
``geosparse[torch]`` extra; torch is imported when the backend is built, so listing backends
and checking a spec work without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import numpy as np

from ..compat import Unpack
from ..errors import CheckpointError, ModelUnavailableError
from ..limits import MAX_PROCESSES, MAX_RENDER_SIDE
from ..options import Range, check_fields
from .registry import Completion, check_inputs, register_backend

__all__ = ["LearnedOptions", "LearnedBackend", "SHIPPED_CHECKPOINT", "shipped_checkpoint_path"]

#: The shipped model's file inside the package (see docs/learned.md for how it was made).
SHIPPED_CHECKPOINT = "learned_default.safetensors"


def shipped_checkpoint_path():
    """Path of the model shipped in the package."""
    return resources.files("geosparse").joinpath("data", SHIPPED_CHECKPOINT)


@dataclass(frozen=True)
class LearnedOptions:
    """Options of the ``learned`` backend.

    checkpoint : a ``.safetensors`` file of ``geosparse train``; None = the shipped model.
    device : ``cpu`` or ``cuda``.
    threads : torch CPU threads during a completion (torch's own setting is restored
        afterwards). 1 by default: on a machine shared with other work, more threads that wait
        for each other were up to ten times slower.
    downscale : the integer factor the frame is reduced by before the network runs; None = the
        one that brings it nearest to the training scale (2 at 640×480, 1 at 304×228;
        :func:`geosparse.learn.working_downscale`).
    """

    checkpoint: str | Path | None = None
    device: Literal["cpu", "cuda"] = "cpu"
    threads: Annotated[int, Range(1, MAX_PROCESSES)] = 1
    downscale: Annotated[int, Range(1, MAX_RENDER_SIDE)] | None = None

    def __post_init__(self):
        check_fields(self, "backend 'learned'")


def _import_learn():
    try:
        from .. import learn
    except ImportError as exc:
        raise ModelUnavailableError(
            f"the learned backend needs torch and safetensors ({exc}); install them with: "
            "pip install 'geosparse[torch]'"
        ) from None
    return learn


class LearnedBackend:
    """A small U-Net over RGB, sparse depth, its mask, a nearest pre-fill and the distance to
    the nearest sample, predicting a correction to the pre-fill in log depth normalised by
    the median of the sparse values (docs/learned.md).

    Frames of any size: the network runs at its working scale (a 640×480 frame at 320×240),
    padded to its multiple, and the result is brought back to full size with the sparse values
    restored; the output never leaves 1.5× the range of the sparse values
    (:mod:`geosparse.learn.inference`). Cost per frame: see docs/learned.md
    (benchmarks/bench_learned.py).
    """

    name = "learned"

    def __init__(self, options: LearnedOptions = LearnedOptions()):
        learn = _import_learn()
        self.options = options
        self.device = learn.resolve_device(options.device)
        path = shipped_checkpoint_path() if options.checkpoint is None else str(options.checkpoint)
        if options.checkpoint is None and not path.is_file():
            raise CheckpointError(
                f"the shipped model {path} is missing from this installation; reinstall "
                "geosparse, or pass checkpoint=PATH of a model made with 'geosparse train'"
            )
        self.model, self.metadata = learn.load_model(path, self.device, channels_last=True)
        self.checkpoint = str(path)
        self._learn = learn

    def complete(self, rgb, sparse, intrinsics=None) -> np.ndarray:
        return self.complete_with_uncertainty(rgb, sparse, intrinsics).depth

    def complete_with_uncertainty(self, rgb, sparse, intrinsics=None) -> Completion:
        """The depth, its 68 % / 95 % interval half-widths (metres; None for a checkpoint
        without uncertainty) and the number of pixels the output bound changed."""
        rgb, sparse = check_inputs(rgb, sparse)
        with self._learn.torch_threads(self.options.threads):
            result = self._learn.predict_distribution(
                self.model,
                rgb,
                sparse,
                self.device,
                downscale=self.options.downscale,
                intervals=self.metadata.get("intervals"),
            )
        return Completion(result.depth, result.half_width_68, result.half_width_95, result.bounded)


@register_backend("learned")
def learned(**options: Unpack[LearnedOptions]) -> LearnedBackend:
    """Factory of the registry: options as in :class:`LearnedOptions`."""
    return LearnedBackend(LearnedOptions(**options))
