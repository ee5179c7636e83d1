"""The ``marigold-dc`` backend: Marigold-DC depth completion (docs/method.md, Marigold-DC), the paper's model.

Spec: ``marigold-dc:checkpoint=prs-eth/marigold-depth-v1-0,steps=50,ensemble=10,seed=2024``.
Needs the extra ``geosparse[marigold]`` (torch, diffusers, transformers, accelerate) and the
checkpoint on disk: a local directory, or a Hugging Face id already in the local cache. Nothing
is ever downloaded, so a missing checkpoint fails at once instead of waiting on the network.

torch and diffusers are imported when the backend is built, not when this module is imported:
listing backends or ``import geosparse`` works without them.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np

from ..compat import Unpack
from ..errors import ConfigError, ModelUnavailableError
from ..options import POSITIVE, Range, check_fields
from .registry import check_inputs, register_backend

__all__ = [
    "MarigoldDCConfig",
    "MarigoldDCBackend",
    "ModelUnavailableError",
    "CPUFallbackWarning",
    "DEFAULT_CHECKPOINT",
    "EMPTY_TEXT_EMBEDDING_FILE",
]

DEFAULT_CHECKPOINT = "prs-eth/marigold-depth-v1-0"
#: A checkpoint directory without tokenizer and text encoder must hold the empty-prompt
#: embedding (tensor ``embedding``, shape (1, n, C)) in this file.
EMPTY_TEXT_EMBEDDING_FILE = "empty_text_embedding.safetensors"
INSTALL_HINT = "install it with: pip install 'geosparse[marigold]'"
#: Marigold-DC's own fallback without CUDA (full settings take minutes per step on a CPU).
CPU_STEPS = 10
CPU_PROCESSING_RESOLUTION = 512
#: Values of the ``dtype`` and ``latent_dtype`` options besides "auto", and the torch dtype each names.
DTYPES = {
    "bf16": "bfloat16",
    "bfloat16": "bfloat16",
    "fp16": "float16",
    "float16": "float16",
    "fp32": "float32",
    "float32": "float32",
}
DtypeName = Literal["auto", "bf16", "bfloat16", "fp16", "float16", "fp32", "float32"]


class CPUFallbackWarning(UserWarning):
    """Marigold-DC runs on the CPU, with reduced defaults."""


@dataclass(frozen=True)
class MarigoldDCConfig:
    """Options of the ``marigold-dc`` backend (None = the default for the device).

    checkpoint : Hugging Face id (resolved from the local cache only) or a local directory.
    steps : DDIM steps (50 on CUDA, 10 on CPU). ensemble : runs per image, per-pixel median.
    processing_resolution : long side the image is resized to (768 on CUDA, 512 on CPU; 0 = input size).
    seed : seed of the initial noise, drawn on the device (same seed, same output).
    dtype : "auto" (bf16 on CUDA, fp32 on CPU), bf16, fp16 or fp32: the networks' dtype.
    latent_dtype : "auto" (= dtype, as Marigold-DC), bf16, fp16 or fp32: the optimised noisy
        latent's dtype; fp32 keeps it in float32 while the networks run in bf16.
    device : "auto", "cpu", "cuda", "cuda:1", ...
    tiny_vae : id or directory of a diffusers ``AutoencoderTiny`` (e.g. madebyollin/taesd) that
        replaces the VAE: faster, slightly less accurate.
    lr_latent, lr_affine : Adam learning rates of the latent and of scale/shift.
    guidance : False gives plain Marigold depth fitted to the sparse range (a control, not completion).
    """

    checkpoint: str | Path = DEFAULT_CHECKPOINT
    steps: Annotated[int, Range(1)] | None = None
    ensemble: Annotated[int, Range(1)] = 1
    processing_resolution: Annotated[int, Range(0)] | None = None
    seed: int | None = 2024
    dtype: DtypeName = "auto"
    latent_dtype: DtypeName = "auto"
    device: str = "auto"
    tiny_vae: str | Path | None = None
    lr_latent: Annotated[float, POSITIVE] = 0.05
    lr_affine: Annotated[float, POSITIVE] = 0.005
    guidance: bool = True

    def __post_init__(self):
        check_fields(self, "backend 'marigold-dc'")


def _import_torch():
    try:
        import diffusers  # noqa: F401
        import torch

        from . import marigold_guidance
    except ImportError as exc:
        raise ModelUnavailableError(
            f"the marigold-dc backend needs torch and diffusers ({exc}); {INSTALL_HINT}"
        ) from None
    return torch, marigold_guidance


def _is_hub_id(name: str) -> bool:
    """``owner/name`` that is not a path on this machine."""
    return name.count("/") == 1 and not name.startswith((".", "/", "~")) and not Path(name).exists()


def _unavailable(checkpoint: str, why: str) -> ModelUnavailableError:
    hub_id = checkpoint if _is_hub_id(checkpoint) else DEFAULT_CHECKPOINT
    return ModelUnavailableError(
        f"Marigold checkpoint {checkpoint!r} is not available ({why}); pass checkpoint=/path/to/dir "
        f"with a local copy, or download it once into the Hugging Face cache with 'hf download {hub_id}'"
    )


def resolve_checkpoint(checkpoint: str) -> Path:
    """A local directory as is; a Hugging Face id → its snapshot in the local cache (never downloads)."""
    path = Path(checkpoint).expanduser()
    if path.is_dir():
        return path
    if not _is_hub_id(checkpoint):
        raise _unavailable(checkpoint, "no such directory")
    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import HFValidationError, LocalEntryNotFoundError

    try:
        return Path(snapshot_download(checkpoint, local_files_only=True))
    except (LocalEntryNotFoundError, HFValidationError, OSError) as exc:
        raise _unavailable(checkpoint, f"not in the local Hugging Face cache: {type(exc).__name__}") from None


def _resolve_device(torch, config: MarigoldDCConfig):
    if config.device != "auto":
        try:
            device = torch.device(config.device)
        except RuntimeError as exc:
            raise ConfigError(f"marigold-dc option device={config.device!r} is not a device: {exc}") from None
        if device.type == "cuda" and not torch.cuda.is_available():
            raise ConfigError("marigold-dc option device=cuda, but CUDA is not available; use device=cpu")
        return device
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def _settings_for(config: MarigoldDCConfig, device, dtype, latent_dtype, guidance_module):
    steps, resolution = config.steps, config.processing_resolution
    if device.type == "cpu":
        reduced = []
        if steps is None:
            steps = CPU_STEPS
            reduced.append(f"steps={CPU_STEPS}")
        if resolution is None:
            resolution = CPU_PROCESSING_RESOLUTION
            reduced.append(f"processing_resolution={CPU_PROCESSING_RESOLUTION}")
        if config.device == "auto":
            _warn_cpu_fallback(config, dtype, reduced)
    return guidance_module.GuidanceSettings(
        steps=steps or 50,
        ensemble=config.ensemble,
        processing_resolution=768 if resolution is None else resolution,
        lr_latent=float(config.lr_latent),
        lr_affine=float(config.lr_affine),
        guidance=bool(config.guidance),
        latent_dtype=latent_dtype,
    )


def _warn_cpu_fallback(config: MarigoldDCConfig, dtype, reduced: list[str]) -> None:
    """The warning of ``device=auto`` without CUDA: what is reduced, and what is not."""
    message = f"CUDA is not available: marigold-dc runs on the CPU in {str(dtype).removeprefix('torch.')}"
    if reduced:
        message += f" with {' and '.join(reduced)} (set them to override)"
    if config.ensemble > 1:
        # An option the user set is not overridden; Marigold-DC's script would use 1 here.
        message += (
            f"; ensemble={config.ensemble} is kept (Marigold-DC's own script uses 1 on the CPU; "
            "set ensemble=1 for its setting)"
        )
    warnings.warn(message + "; expect minutes per image", CPUFallbackWarning, stacklevel=5)


def _torch_dtypes(torch, config: MarigoldDCConfig, device):
    """The networks' dtype and the latent's (None = the networks')."""
    dtype, latent_dtype = (
        None if name.lower() == "auto" else getattr(torch, DTYPES[name.lower()])
        for name in (config.dtype, config.latent_dtype)
    )
    if dtype is None:
        dtype = torch.bfloat16 if device.type == "cuda" else torch.float32
    return dtype, latent_dtype


def load_pipeline(config: MarigoldDCConfig, device, dtype):
    """The diffusers Marigold depth pipeline of ``config.checkpoint`` with the empty-text embedding set.

    The scheduler is rebuilt with trailing timestep spacing (docs/method.md; it is also what makes
    few-step DDIM work for Marigold).
    """
    from diffusers import AutoencoderTiny, MarigoldDepthPipeline
    from safetensors.torch import load_file

    root = resolve_checkpoint(str(config.checkpoint))
    index_file = root / "model_index.json"
    if not index_file.is_file():
        raise _unavailable(config.checkpoint, f"{index_file} is missing: not a diffusers pipeline directory")
    try:
        index = json.loads(index_file.read_text())
    except (OSError, ValueError) as exc:
        raise _unavailable(config.checkpoint, f"unreadable {index_file.name}: {exc}") from None
    embedding_file = root / EMPTY_TEXT_EMBEDDING_FILE
    has_text_encoder = (index.get("text_encoder") or [None])[0] is not None
    if not has_text_encoder and not embedding_file.is_file():
        raise _unavailable(config.checkpoint, f"it has no text encoder and no {EMPTY_TEXT_EMBEDDING_FILE}")
    without_text = {"text_encoder": None, "tokenizer": None} if embedding_file.is_file() else {}
    pipe = _load(MarigoldDepthPipeline, root, str(config.checkpoint), dtype, **without_text)
    if config.tiny_vae:
        tiny_vae = str(config.tiny_vae)
        pipe.vae = _load(AutoencoderTiny, resolve_checkpoint(tiny_vae), tiny_vae, dtype)
    if without_text:
        pipe.empty_text_embedding = load_file(str(embedding_file))["embedding"]
    return _prepared(pipe, device, dtype)


def _load(cls, root: Path, name: str, dtype, **components):
    """``cls.from_pretrained`` from local files only, its failures as one-line errors."""
    try:
        return cls.from_pretrained(root, local_files_only=True, dtype=dtype, **components)
    except (OSError, ValueError, KeyError) as exc:
        first_line = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise _unavailable(name, f"loading failed: {first_line}") from None


def _prepared(pipe, device, dtype):
    """``pipe`` on ``device`` in ``dtype`` with trailing DDIM spacing and the empty-text embedding set.

    The text encoder is run once for the embedding of the empty prompt and then dropped.
    """
    import torch

    if getattr(pipe, "empty_text_embedding", None) is None:
        if getattr(pipe, "text_encoder", None) is None or getattr(pipe, "tokenizer", None) is None:
            raise ConfigError(
                "the Marigold pipeline has no empty_text_embedding and no text encoder "
                "to make it; set pipeline.empty_text_embedding"
            )
        with torch.no_grad():
            ids = pipe.tokenizer(
                "",
                padding="do_not_pad",
                max_length=pipe.tokenizer.model_max_length,
                truncation=True,
                return_tensors="pt",
            ).input_ids
            pipe.empty_text_embedding = pipe.text_encoder(ids.to(pipe.text_encoder.device))[0]
    pipe.text_encoder = pipe.tokenizer = None
    pipe = pipe.to(device=device)
    if pipe.dtype != dtype:  # casting an already matching pipeline only makes diffusers log warnings
        pipe = pipe.to(dtype=dtype)
    pipe.scheduler = type(pipe.scheduler).from_config(pipe.scheduler.config, timestep_spacing="trailing")
    return pipe


class MarigoldDCBackend:
    """Marigold-DC: guided diffusion depth completion.

    Build it with :func:`~geosparse.completion.get_backend` (``"marigold-dc:steps=50,ensemble=10"``)
    or directly; ``pipeline=`` takes an already built diffusers Marigold depth pipeline (with a
    text encoder or its ``empty_text_embedding`` set) instead of loading ``config.checkpoint``;
    it is moved to the backend's device and dtype and its scheduler gets trailing spacing.

    Cost: ``ensemble × steps`` U-Net and VAE-decoder forward + backward passes per image at the
    processing resolution.
    """

    name = "marigold-dc"

    def __init__(self, config: MarigoldDCConfig | None = None, *, pipeline=None):
        self.config = config or MarigoldDCConfig()
        torch, self._guidance = _import_torch()
        self.device = _resolve_device(torch, self.config)
        self.dtype, latent_dtype = _torch_dtypes(torch, self.config, self.device)
        if pipeline is None:
            self.pipeline = load_pipeline(self.config, self.device, self.dtype)
        else:
            self.pipeline = _prepared(pipeline, self.device, self.dtype)
        # After loading, so that a missing checkpoint is the only message.
        self.settings = _settings_for(self.config, self.device, self.dtype, latent_dtype, self._guidance)

    def complete(self, rgb, sparse, intrinsics=None) -> np.ndarray:
        """(H, W, 3) uint8 + (H, W) float32 sparse metres → (H, W) float32 dense metres.

        ``intrinsics`` is not used: Marigold works on the image alone.
        """
        rgb, sparse = check_inputs(rgb, sparse)
        return self._guidance.guided_completion(
            self.pipeline,
            rgb,
            sparse,
            self.settings,
            seed=self.config.seed,
            device=self.device,
            dtype=self.dtype,
        )


@register_backend("marigold-dc")
def marigold_dc(**options: Unpack[MarigoldDCConfig]) -> MarigoldDCBackend:
    """Factory of the registry: options as in :class:`MarigoldDCConfig`."""
    return MarigoldDCBackend(MarigoldDCConfig(**options))
