"""``torch-module``: a PyTorch depth-completion network of one's own as a backend.

:class:`TorchModuleBackend` wraps an ``nn.Module`` whose ``forward`` takes the field's usual
inputs as (B, C, H, W) tensors, in the order of ``inputs`` (any of):

- ``rgb``: (B, 3, H, W), normalised by ``rgb``: ``unit`` (values / 255, in [0, 1]),
  ``imagenet`` ((values / 255 − mean) / std with ImageNet's mean (0.485, 0.456, 0.406) and std
  (0.229, 0.224, 0.225)), or ``raw`` (0..255 as floats);
- ``sparse``: (B, 1, H, W) sparse depth × ``depth_scale`` (network units per metre; 1 = metres),
  0 = no point;
- ``mask``: (B, 1, H, W) 1 at the sparse points, 0 elsewhere;
- ``intrinsics``: (B, 4) fx, fy, cx, cy in pixels; ``K``: (B, 3, 3) the camera matrix.

It returns (B, 1, H, W) depth in network units (÷ ``depth_scale`` gives metres); a tuple or
list gives its first element, a dict its ``output`` key. One frame runs per forward (B = 1),
under ``torch.inference_mode`` with the module in ``eval()`` mode, on ``device`` in ``dtype``
(the inputs cast to it; the output comes back as float32 metres). ``multiple_of`` pads the
bottom and right of every input to a multiple of that many pixels (RGB by edge replication,
sparse depth and mask with zeros; the intrinsics are unchanged by such padding) for networks
that downsample, and crops the output back.

Weights come from a ``.safetensors`` file (:func:`load_state`); a pickle checkpoint (``.pt``,
``.pth``, ``.ckpt``) runs whatever code it holds when it is loaded, so it is refused unless
``unsafe_pickle=True`` says the file is trusted. torch is imported when a backend is built,
not when this module is.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np

from ..errors import (
    BackendOutputError,
    CheckpointError,
    ConfigError,
    GeosparseError,
    ModelUnavailableError,
    PluginError,
)
from ..intrinsics import Intrinsics
from ..options import POSITIVE, Range
from ..plugins import load_target
from .registry import register_backend

if TYPE_CHECKING:
    import torch

__all__ = ["TorchModuleBackend", "load_state", "INPUTS", "IMAGENET_MEAN", "IMAGENET_STD"]

#: The inputs a network may take, by name.
INPUTS = ("rgb", "sparse", "mask", "intrinsics", "K")
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
RgbNormalisation = Literal["unit", "imagenet", "raw"]
DType = Literal["float32", "float16", "bfloat16"]
_PICKLE_SUFFIXES = (".pt", ".pth", ".ckpt", ".bin", ".pkl", ".tar")


class TorchModuleBackend:
    """A backend running ``module`` (an ``nn.Module``) on one frame at a time (module notes).

    Parameters
    ----------
    module : the network, with its weights loaded (or see ``weights``).
    inputs : the names of ``forward``'s arguments in order, among :data:`INPUTS`.
    rgb : the RGB normalisation, ``unit``, ``imagenet`` or ``raw``.
    depth_scale : network depth units per metre (1 = metres, 1000 = millimetres).
    device : torch device (``cpu``, ``cuda``, ``cuda:1``); dtype : the module's and inputs' dtype.
    multiple_of : pad H and W to a multiple of this many pixels (1 = no padding).
    output : the key of a dict output.
    weights : a ``.safetensors`` state dict to load into ``module`` first (None: as it is).
    strict : every key of the state dict must match the module's (``load_state_dict``).
    unsafe_pickle : allow a pickle checkpoint for ``weights`` (runs its code; trusted files only).
    name : the backend's name in messages.
    """

    def __init__(
        self,
        module: torch.nn.Module,
        *,
        inputs: Sequence[str] = ("rgb", "sparse"),
        rgb: RgbNormalisation = "unit",
        depth_scale: float = 1.0,
        device: str = "cpu",
        dtype: DType = "float32",
        multiple_of: int = 1,
        output: str | None = None,
        weights: str | Path | None = None,
        strict: bool = True,
        unsafe_pickle: bool = False,
        name: str = "torch-module",
    ) -> None:
        import torch

        self.name = name
        self.inputs = _check_inputs(inputs)
        if rgb not in ("unit", "imagenet", "raw"):
            raise ConfigError(f"rgb must be 'unit', 'imagenet' or 'raw', got {rgb!r}")
        if not depth_scale > 0 or int(multiple_of) < 1:
            raise ConfigError(
                f"depth_scale must be > 0 and multiple_of >= 1, got {depth_scale}, {multiple_of}"
            )
        if not isinstance(module, torch.nn.Module):
            raise PluginError(
                f"backend {name!r}: the model is a {type(module).__name__}, not a torch.nn.Module"
            )
        self.rgb, self.depth_scale, self.multiple_of, self.output = (
            rgb,
            float(depth_scale),
            int(multiple_of),
            output,
        )
        self.device, self.dtype = _device(device), getattr(torch, dtype)
        if weights is not None:
            state = load_state(weights, unsafe_pickle=unsafe_pickle)
            _load_into(module, state, weights, strict)
        self.module = module.to(self.device, self.dtype).eval()

    def complete(
        self, rgb: np.ndarray, sparse: np.ndarray, intrinsics: Intrinsics | None = None
    ) -> np.ndarray:
        """(H, W, 3) uint8 + (H, W) float32 metres → (H, W) float32 metres."""
        import torch

        h, w = sparse.shape
        with torch.inference_mode():
            args = [self._tensor(name, rgb, sparse, intrinsics) for name in self.inputs]
            result = self.module(*args)
            depth = self._depth_of(result)
            if tuple(depth.shape) != (1, 1, *_padded_size(args)):
                raise BackendOutputError(
                    f"backend {self.name!r}: the network returned a tensor of shape {tuple(depth.shape)}; "
                    f"it must be (B, 1, H, W) = (1, 1, {_padded_size(args)[0]}, {_padded_size(args)[1]})"
                )
            dense = depth[0, 0, :h, :w].float() / self.depth_scale
            return dense.cpu().numpy().astype(np.float32)

    def _tensor(self, name, rgb, sparse, intrinsics):
        import torch
        import torch.nn.functional as F

        h, w = sparse.shape
        pad = (0, -w % self.multiple_of, 0, -h % self.multiple_of)
        if name in ("intrinsics", "K"):
            if intrinsics is None:
                raise ConfigError(
                    f"backend {self.name!r} takes the camera intrinsics; give them (--intrinsics)"
                )
            fx, fy, cx, cy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
            values = [fx, fy, cx, cy] if name == "intrinsics" else [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
            return torch.tensor([values], dtype=torch.float64).to(self.device, self.dtype)
        if name == "rgb":
            image = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].to(torch.float32)
            if self.rgb != "raw":
                image = image / 255.0
            if self.rgb == "imagenet":
                image = (image - torch.tensor(IMAGENET_MEAN)[:, None, None]) / torch.tensor(IMAGENET_STD)[
                    :, None, None
                ]
            if any(pad):
                image = F.pad(image, pad, mode="replicate")
            return image.to(self.device, self.dtype)
        values = (
            sparse * np.float32(self.depth_scale) if name == "sparse" else (sparse > 0).astype(np.float32)
        )
        return F.pad(torch.from_numpy(np.ascontiguousarray(values))[None, None], pad).to(
            self.device, self.dtype
        )

    def _depth_of(self, result):
        import torch

        if isinstance(result, dict):
            if self.output is None or self.output not in result:
                raise BackendOutputError(
                    f"backend {self.name!r}: the network returned a dict with keys {sorted(result)}; "
                    "name the depth's key with output=KEY"
                )
            result = result[self.output]
        elif isinstance(result, (tuple, list)) and result:
            result = result[0]
        if not isinstance(result, torch.Tensor):
            raise BackendOutputError(
                f"backend {self.name!r}: the network returned a {type(result).__name__}, not a tensor"
            )
        return result


def _padded_size(args) -> tuple[int, int]:
    """(H, W) of the padded image inputs among ``args`` (the first 4-d one)."""
    image = next(a for a in args if a.dim() == 4)
    return int(image.shape[2]), int(image.shape[3])


def _check_inputs(inputs) -> tuple[str, ...]:
    names = tuple(inputs.split("+")) if isinstance(inputs, str) else tuple(inputs)
    unknown = [n for n in names if n not in INPUTS]
    if unknown or not names or len(set(names)) != len(names):
        raise ConfigError(
            f"inputs must be distinct names among {', '.join(INPUTS)} joined by '+', got {inputs!r}"
        )
    if not {"rgb", "sparse", "mask"} & set(names):
        raise ConfigError(f"inputs {inputs!r} give the network neither the image nor the sparse depth")
    return names


def _device(device: str):
    import torch

    try:
        chosen = torch.device(device)
    except RuntimeError:
        raise ConfigError(f"device {device!r} is not a torch device; use cpu, cuda or cuda:N") from None
    if chosen.type == "cuda" and not torch.cuda.is_available():
        raise ModelUnavailableError(
            f"device {device!r} asked for, but torch sees no CUDA GPU here; use device=cpu"
        )
    return chosen


def load_state(path, *, unsafe_pickle: bool = False) -> dict:
    """The state dict (name → tensor) of a checkpoint file.

    ``.safetensors`` is read with safetensors (no code runs). A pickle checkpoint is refused
    with :class:`~geosparse.errors.CheckpointError` unless ``unsafe_pickle``; with it, a dict
    holding ``state_dict`` or ``model`` gives that entry.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist; give the path of a .safetensors file")
    if path.suffix == ".safetensors":
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        try:
            return load_file(str(path))
        except (SafetensorError, OSError, ValueError) as exc:
            raise CheckpointError(f"{path} is not a readable safetensors file ({exc})") from None
    if not unsafe_pickle:
        kind = (
            "a pickle checkpoint"
            if path.suffix in _PICKLE_SUFFIXES
            else f"not a .safetensors file ({path.suffix})"
        )
        raise CheckpointError(
            f"{path} is {kind}: loading a pickle runs any code it holds. Convert it once with "
            "safetensors.torch.save_file(torch.load(PATH, weights_only=True), 'net.safetensors'), "
            "or pass unsafe_pickle=true if you trust the file"
        )
    import torch

    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise CheckpointError(
            f"{path} cannot be read as a torch checkpoint: {type(exc).__name__}: {exc}"
        ) from None
    for key in ("state_dict", "model"):
        if isinstance(state, dict) and isinstance(state.get(key), dict):
            return state[key]
    if not isinstance(state, dict):
        raise CheckpointError(f"{path} holds a {type(state).__name__}, not a state dict")
    return state


def _load_into(module, state: dict, path, strict: bool) -> None:
    try:
        outcome = module.load_state_dict(state, strict=strict)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        raise CheckpointError(
            f"{path} does not fit the network: {' '.join(first[:3])[:400]}; check the model and "
            "the checkpoint, or pass strict=false to load the keys that match"
        ) from None
    return outcome


@register_backend("torch-module")
def _torch_module(
    model: str,
    weights: str | None = None,
    inputs: str = "rgb+sparse",
    rgb: RgbNormalisation = "unit",
    depth_scale: Annotated[float, POSITIVE] = 1.0,
    device: str = "cpu",
    dtype: DType = "float32",
    multiple_of: Annotated[int, Range(1)] = 1,
    output: str | None = None,
    strict: bool = True,
    unsafe_pickle: bool = False,
) -> TorchModuleBackend:
    """``torch-module:model=package.module:Net,weights=net.safetensors,...``: ``model`` names a
    class or function (``package.module:attr`` or ``path/file.py:attr``) called without
    arguments to build the ``nn.Module``; the other options as :class:`TorchModuleBackend`'s."""
    what = f"backend 'torch-module' (model={model})"
    factory = load_target(model, what)
    try:
        module = factory()
    except GeosparseError:
        raise
    except Exception as exc:
        raise PluginError(f"{what}: building the model raised {type(exc).__name__}: {exc}") from None
    return TorchModuleBackend(
        module,
        inputs=_check_inputs(inputs),
        rgb=rgb,
        depth_scale=depth_scale,
        device=device,
        dtype=dtype,
        multiple_of=multiple_of,
        output=output,
        weights=weights,
        strict=strict,
        unsafe_pickle=unsafe_pickle,
        name="torch-module",
    )
