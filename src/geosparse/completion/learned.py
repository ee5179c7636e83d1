"""The ``learned`` backend: the project's own depth-completion network (:mod:`geosparse.learn`).

Spec: ``learned`` (the shipped model, trained on synthetic rooms) or
``learned:checkpoint=PATH,device=cpu|cuda,threads=N`` with a checkpoint written by
``geosparse train`` (``best.safetensors`` or ``last.safetensors``). Needs the
``geosparse[torch]`` extra; torch is imported when the backend is built, so listing backends
and checking a spec work without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, Unpack

import numpy as np

from ..errors import CheckpointError, ModelUnavailableError
from ..options import Range, check_fields
from .registry import check_inputs, register_backend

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
    """

    checkpoint: str | Path | None = None
    device: Literal["cpu", "cuda"] = "cpu"
    threads: Annotated[int, Range(1)] = 1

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

    Frames of any size: they are padded to the network's multiple (32 pixels for the shipped
    model) and the prediction cut back. Cost per 304×228 frame: see docs/learned.md
    (benchmarks/bench_learned.py).
    """

    name = "learned"

    def __init__(self, options: LearnedOptions = LearnedOptions()):
        learn = _import_learn()
        self.options = options
        self.device = learn.resolve_device(options.device)
        path = shipped_checkpoint_path() if options.checkpoint is None else str(options.checkpoint)
        if options.checkpoint is None and not path.is_file():
            raise CheckpointError(f"the shipped model {path} is missing from this installation; reinstall "
                                  "geosparse, or pass checkpoint=PATH of a model made with 'geosparse train'")
        self.model, self.metadata = learn.load_model(path, self.device, channels_last=True)
        self.checkpoint = str(path)
        self._learn = learn

    def complete(self, rgb, sparse, intrinsics=None) -> np.ndarray:
        rgb, sparse = check_inputs(rgb, sparse)
        with self._learn.torch_threads(self.options.threads):
            return self._learn.predict(self.model, rgb, sparse, self.device)


@register_backend("learned")
def learned(**options: Unpack[LearnedOptions]) -> LearnedBackend:
    """Factory of the registry: options as in :class:`LearnedOptions`."""
    return LearnedBackend(LearnedOptions(**options))
