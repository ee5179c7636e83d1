"""Checkpoints: safetensors files with a JSON header describing the model (never pickle).

A checkpoint holds the network's tensors under ``model.<name>`` and, in the safetensors
metadata under the key ``geosparse``, a JSON object::

    {"format": "geosparse-learned", "format_version": 1, "architecture": "sparse-unet",
     "model": {"widths": [...]}, "inputs": {"channels": [...], "pyramid": [...], ...},
     "output": "...", "training": {...}}

A training run's checkpoints also hold the optimizer's tensors under ``optimizer.<i>.<name>``
and its position in ``"train_state"``; the backend reads only the model part, so any of a
run's checkpoints can be used for completion. Reading checks the format, the architecture,
the input channels and every tensor's name and shape, and raises
:class:`~geosparse.errors.CheckpointError` with one line saying what is wrong.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from ..errors import CheckpointError, ConfigError
from ..io import atomic_write
from .model import (
    ARCHITECTURE,
    PYRAMID_CHANNELS,
    RGB_MEAN,
    RGB_STD,
    DepthCompletionNet,
    ModelConfig,
    input_channels,
)

__all__ = ["Checkpoint", "save_checkpoint", "read_checkpoint", "load_model", "model_metadata"]

FORMAT = "geosparse-learned"
FORMAT_VERSION = 1
METADATA_KEY = "geosparse"
MODEL_PREFIX = "model."
OUTPUT_FORMULA = "metres = s * exp(log(prefill / s) + network output)"
UNCERTAINTY_FORMULA = "uncertainty branch output = log Laplace scale of log(truth) - log(prediction)"
OPTIMIZER_PREFIX = "optimizer."


@dataclass
class Checkpoint:
    """What a checkpoint file holds: the model's metadata and tensors, and optionally the
    optimizer's tensors and the training state."""

    metadata: dict
    model_tensors: dict[str, torch.Tensor]
    optimizer_tensors: dict[str, torch.Tensor] = field(default_factory=dict)

    @property
    def model_config(self) -> ModelConfig:
        return ModelConfig.from_dict(self.metadata["model"])

    @property
    def train_state(self) -> dict | None:
        return self.metadata.get("train_state")

    def build_model(
        self, device: str | torch.device = "cpu", channels_last: bool = False
    ) -> DepthCompletionNet:
        """The network with these weights, in eval mode on ``device`` (in channels-last memory
        layout with ``channels_last``, faster on CPU with channels-last inputs)."""
        model = DepthCompletionNet(self.model_config)
        model.load_state_dict(self.model_tensors, strict=True)
        model.to(device, memory_format=torch.channels_last if channels_last else torch.contiguous_format)
        return model.eval()


def model_metadata(model: DepthCompletionNet) -> dict:
    """The JSON header that describes ``model``'s architecture, inputs and output."""
    return _declared(model.config)


def _declared(config: ModelConfig) -> dict:
    """The header of a model with ``config``: what this geosparse feeds it and reads from it."""
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "architecture": ARCHITECTURE,
        "model": config.to_dict(),
        "inputs": {
            "channels": list(input_channels(config)),
            "pyramid": list(PYRAMID_CHANNELS),
            "s": "median of the frame's positive sparse depths (metres)",
            "rgb": f"(value / 255 - {RGB_MEAN}) / {RGB_STD}",
            "multiple": 2 ** len(config.widths),
            "padding": "right and bottom to the multiple; image edge-replicated, sparse empty",
        },
        "output": OUTPUT_FORMULA,
        **({"uncertainty": UNCERTAINTY_FORMULA} if config.uncertainty else {}),
    }


def _check_declared(path: Path, metadata: dict, config: ModelConfig) -> None:
    """Refuse a header that declares an input or output convention other than the one this
    geosparse uses (an RGB normalisation, padding multiple or output formula it would not honour)."""
    expected = _declared(config)
    inputs = metadata.get("inputs")
    if not isinstance(inputs, dict):
        raise CheckpointError(f"checkpoint {path} has no 'inputs' description (a JSON object)")
    declared = {f"inputs.{k}": v for k, v in inputs.items()}
    declared.update({k: metadata[k] for k in ("output", "uncertainty") if k in metadata})
    wanted = {f"inputs.{k}": v for k, v in expected["inputs"].items()}
    wanted.update({k: expected[k] for k in ("output", "uncertainty") if k in expected})
    for name, value in declared.items():
        if name in wanted and value != wanted[name]:
            raise CheckpointError(
                f"checkpoint {path} declares {name} = {value!r}, but this geosparse uses "
                f"{wanted[name]!r}; it was written for another version of the model and cannot be run "
                "as declared"
            )
    if "uncertainty" in declared and not config.uncertainty:
        raise CheckpointError(
            f"checkpoint {path} declares an uncertainty output, but its model settings have none"
        )


def save_checkpoint(
    path,
    model: DepthCompletionNet,
    *,
    training: dict | None = None,
    optimizer: torch.optim.Optimizer | None = None,
    train_state: dict | None = None,
    intervals: dict | None = None,
) -> Path:
    """Write ``model`` (and optionally the optimizer and training state) to ``path`` atomically.

    ``training`` describes how the weights were made (free-form JSON, e.g. the command);
    ``train_state`` is what a resumed run needs besides the tensors (JSON); ``intervals`` the
    measured quantiles of the normalised error that the predictive intervals use (JSON:
    ``{"68": q, "95": q, ...}``, :func:`~geosparse.learn.training.interval_quantiles`).
    """
    metadata = model_metadata(model)
    if training is not None:
        metadata["training"] = training
    if intervals is not None:
        metadata["intervals"] = intervals
    tensors = {MODEL_PREFIX + k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    if optimizer is not None:
        state = optimizer.state_dict()
        for index, values in state["state"].items():
            for name, value in values.items():
                tensors[f"{OPTIMIZER_PREFIX}{index}.{name}"] = (
                    torch.as_tensor(value).detach().cpu().contiguous()
                )
        metadata["optimizer_param_groups"] = state["param_groups"]
    if train_state is not None:
        metadata["train_state"] = train_state
    path = Path(path)
    with atomic_write(path, suffix=".safetensors") as tmp:
        save_file(tensors, str(tmp), metadata={METADATA_KEY: json.dumps(metadata, sort_keys=True)})
    return path


def read_checkpoint(path) -> Checkpoint:
    """Read and check a checkpoint file; raises :class:`CheckpointError` on any problem."""
    path = Path(path)
    if path.is_dir():
        hint = next(
            (str(path / n) for n in ("best.safetensors", "last.safetensors") if (path / n).is_file()), None
        )
        raise CheckpointError(
            f"checkpoint {path} is a folder, not a file; give the .safetensors file"
            + (f", e.g. {hint}" if hint else " written by 'geosparse train' (OUT/best.safetensors)")
        )
    if not path.is_file():
        raise CheckpointError(
            f"checkpoint {path} does not exist; give the path of a .safetensors file "
            "written by 'geosparse train' (or leave checkpoint out for the shipped model)"
        )
    try:
        with safe_open(str(path), framework="pt") as fh:
            header = fh.metadata() or {}
            tensors = {name: fh.get_tensor(name) for name in fh.keys()}
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise CheckpointError(
            f"checkpoint {path} is not a readable safetensors file (truncated or corrupt?): {_one_line(exc)}"
        ) from None
    metadata = _parse_metadata(path, header)
    model_tensors = {k[len(MODEL_PREFIX) :]: v for k, v in tensors.items() if k.startswith(MODEL_PREFIX)}
    optimizer_tensors = {
        k[len(OPTIMIZER_PREFIX) :]: v for k, v in tensors.items() if k.startswith(OPTIMIZER_PREFIX)
    }
    checkpoint = Checkpoint(metadata, model_tensors, optimizer_tensors)
    _check_tensors(path, checkpoint)
    return checkpoint


def load_model(
    path, device: str | torch.device = "cpu", channels_last: bool = False
) -> tuple[DepthCompletionNet, dict]:
    """The checked network of a checkpoint, in eval mode on ``device``, and its metadata."""
    checkpoint = read_checkpoint(path)
    return checkpoint.build_model(device, channels_last), checkpoint.metadata


def _parse_metadata(path: Path, header: dict) -> dict:
    if METADATA_KEY not in header:
        raise CheckpointError(
            f"checkpoint {path} has no '{METADATA_KEY}' metadata; it was not written by geosparse"
        )
    try:
        metadata = json.loads(header[METADATA_KEY])
    except ValueError:
        raise CheckpointError(
            f"checkpoint {path} has a corrupt '{METADATA_KEY}' metadata header (not JSON)"
        ) from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a {FORMAT} checkpoint")
    if metadata.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {path} has format version {metadata.get('format_version')!r}; this geosparse "
            f"reads version {FORMAT_VERSION}"
        )
    if metadata.get("architecture") != ARCHITECTURE:
        raise CheckpointError(
            f"checkpoint {path} holds architecture {metadata.get('architecture')!r}, not {ARCHITECTURE!r}"
        )
    try:
        config = ModelConfig.from_dict(metadata.get("model") or {})
    except (ConfigError, TypeError, ValueError) as exc:
        raise CheckpointError(f"checkpoint {path} has unusable model settings: {exc}") from None
    intervals = metadata.get("intervals")
    if intervals is not None and not _usable_intervals(intervals):
        raise CheckpointError(
            f"checkpoint {path} has unusable interval quantiles {intervals!r}; they must be "
            "finite numbers with 0 < 68 % quantile < 95 % quantile"
        )
    channels, fed = (metadata.get("inputs") or {}).get("channels"), list(input_channels(config))
    if channels != fed:
        raise CheckpointError(
            f"checkpoint {path} expects input channels {channels}, but this geosparse feeds {fed}"
        )
    _check_declared(path, metadata, config)
    return metadata


def _usable_intervals(intervals) -> bool:
    try:
        q68, q95 = float(intervals["68"]), float(intervals["95"])
    except (TypeError, KeyError, ValueError):
        return False
    return math.isfinite(q95) and 0 < q68 < q95


def _check_tensors(path: Path, checkpoint: Checkpoint) -> None:
    expected = DepthCompletionNet(checkpoint.model_config).state_dict()
    missing = sorted(set(expected) - set(checkpoint.model_tensors))
    unexpected = sorted(set(checkpoint.model_tensors) - set(expected))
    if missing or unexpected:
        raise CheckpointError(
            f"checkpoint {path} does not match its architecture: missing tensors {missing[:3]}, "
            f"unexpected tensors {unexpected[:3]}"
        )
    for name, reference in expected.items():
        tensor = checkpoint.model_tensors[name]
        if tensor.shape != reference.shape or tensor.dtype != reference.dtype:
            raise CheckpointError(
                f"checkpoint {path}: tensor {name} is {tuple(tensor.shape)} {tensor.dtype}, the architecture "
                f"needs {tuple(reference.shape)} {reference.dtype}"
            )
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise CheckpointError(f"checkpoint {path}: tensor {name} holds NaN/inf values")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())
