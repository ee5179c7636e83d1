"""The ``learned`` backend: the project's own depth-completion network (:mod:`geosparse.learn`).

Spec: ``learned`` (the shipped model, trained on synthetic rooms) or
``learned:checkpoint=PATH,device=cpu|cuda`` with a checkpoint written by ``geosparse train``
(``best.safetensors`` or ``last.safetensors``). Needs the ``geosparse[torch]`` extra; torch is
imported when the backend is built, so listing backends works without it.
"""

from __future__ import annotations

from importlib import resources

import numpy as np

from ..errors import CheckpointError, ConfigError, ModelUnavailableError
from . import check_inputs, register_backend

__all__ = ["LearnedBackend", "SHIPPED_CHECKPOINT"]

#: The shipped model's file inside the package (see docs/learned.md for how it was made).
SHIPPED_CHECKPOINT = "learned_default.safetensors"


def shipped_checkpoint_path():
    """Path of the model shipped in the package."""
    return resources.files("geosparse").joinpath("data", SHIPPED_CHECKPOINT)


def _import_learn():
    try:
        from .. import learn
    except ImportError as exc:
        raise ModelUnavailableError(
            f"the learned backend needs torch and safetensors ({exc}); install them with: "
            "pip install 'geosparse[torch]'"
        ) from None
    return learn


@register_backend("learned")
class LearnedBackend:
    """A small U-Net over RGB, sparse depth, its mask, a nearest pre-fill and the distance to
    the nearest sample, predicting a correction to the pre-fill in log depth normalised by
    the median of the sparse values (docs/learned.md).

    Options: ``checkpoint`` (a ``.safetensors`` file of ``geosparse train``; default the
    shipped model), ``device`` (``cpu`` or ``cuda``) and ``threads`` (torch CPU threads during
    a completion, default 1: on a machine shared with other work, more threads that wait for
    each other were up to ten times slower; torch's own setting is restored afterwards).
    Frames of any size: they are padded to the network's multiple (32 pixels for the shipped
    model) and the prediction cut back. Cost per 304×228 frame: see docs/learned.md
    (benchmarks/bench_learned.py).
    """

    name = "learned"

    def __init__(self, checkpoint: str | None = None, device: str = "cpu", threads: int = 1):
        learn = _import_learn()
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ConfigError(f"learned option threads={threads!r} must be a positive integer")
        self.threads = threads
        self.device = learn.resolve_device(str(device))
        path = shipped_checkpoint_path() if checkpoint is None else str(checkpoint)
        if checkpoint is None and not path.is_file():
            raise CheckpointError(f"the shipped model {path} is missing from this installation; reinstall "
                                  "geosparse, or pass checkpoint=PATH of a model made with 'geosparse train'")
        self.model, self.metadata = learn.load_model(path, self.device, channels_last=True)
        self.checkpoint = str(path)
        self._learn = learn

    def complete(self, rgb, sparse, intrinsics=None) -> np.ndarray:
        rgb, sparse = check_inputs(rgb, sparse)
        with self._learn.torch_threads(self.threads):
            return self._learn.predict(self.model, rgb, sparse, self.device)
