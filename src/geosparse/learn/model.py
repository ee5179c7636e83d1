"""The depth-completion network: a small U-Net over RGB, sparse depth and a pre-fill of it.

Inputs (all (B, C, H, W) float32, H and W multiples of :attr:`DepthCompletionNet.multiple`):

- ``rgb`` (B, 3, H, W) in [0, 1];
- ``sparse`` (B, 1, H, W) metres, 0 = no sample;
- ``prefill`` (B, 1, H, W) metres: a fill of the sparse map, by the model's
  ``ModelConfig.prefill`` rule: ``linear`` (barycentric over the Delaunay triangles of the
  samples, the nearest sample outside their hull) or ``nearest`` (the nearest sample's depth);
- ``distance`` (B, 1, H, W) pixels from every pixel to its nearest sample.

:func:`~geosparse.learn.inputs.prefill_and_distance` computes the last two from the sparse map.

Scale-free depth: every depth is divided by the median ``s`` of the sample's sparse values
and taken as a logarithm, so the network sees ``log(d / s)`` and one model serves rooms of
any size and sensors of any unit. The distance is divided by the mean sample spacing
``sqrt(H·W / K)``, so it means the same at every density. The network predicts a
correction ``r`` to the log pre-fill; the output is ``s · exp(log(prefill / s) + r)`` metres.

Uncertainty (``ModelConfig.uncertainty``): a small branch (a 3×3 layer and a 1×1 head) reads
the full-resolution features and the correction ``r`` and predicts the log of the scale ``b``
of a Laplace distribution of the log-depth error, ``log(truth) − log(prediction)``; training
fits it by the Laplace negative log-likelihood (:func:`laplace_nll`), so ``b`` is the
network's own estimate of its mean absolute log-error at every pixel. The branch's input is
detached: learning the uncertainty does not change how the depth is learnt.

Sparsity invariance (after Uhrig et al. 2017): the sparse depth also enters every encoder
level as a mask-normalised average, ``pool(m·log d) / pool(m)`` with its support
``pool(m) > 0``, so a coarse level sees a dense summary of the samples whatever their density.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import ConfigError, ShapeMismatchError

__all__ = [
    "ModelConfig",
    "DepthCompletionNet",
    "INPUT_CHANNELS",
    "ARCHITECTURE",
    "sparse_scale",
    "laplace_nll",
    "LOG_SCALE_RANGE",
    "PREFILLS",
    "input_channels",
]

#: Name of this architecture in checkpoint metadata.
ARCHITECTURE = "sparse-unet"
#: The per-pixel input channels of the first layer, in order.
INPUT_CHANNELS = (
    "red",
    "green",
    "blue",
    "log(sparse / s)",
    "sample mask",
    "log(nearest prefill / s)",
    "distance to nearest sample / sqrt(H*W/K)",
)
#: The pre-fill rules a model can be trained with.
PREFILLS = ("nearest", "linear")
#: Channels of the sparse pyramid entering every coarser encoder level.
PYRAMID_CHANNELS = ("mask-normalised log(sparse / s)", "support")
RGB_MEAN, RGB_STD = 0.45, 0.25
#: The Laplace scale b of the log-depth error is kept in exp(LOG_SCALE_RANGE): 0.2 % to 150 %.
LOG_SCALE_RANGE = (-6.0, 0.4)
#: Channels of the uncertainty branch's hidden layer.
UNCERTAINTY_WIDTH = 16
#: The start of log b before training: b = 0.1, a typical mean log-error of an untrained model.
_INITIAL_LOG_SCALE = -2.3


@dataclass(frozen=True)
class ModelConfig:
    """Shape of the network.

    widths : channels at half resolution and at each further halving; the input is halved
        ``len(widths)`` times, so H and W must be multiples of ``2 ** len(widths)``.
    refine : channels of the full-resolution layer that joins the decoder's output with
        the inputs before the final 1×1 convolution.
    uncertainty : an uncertainty branch predicting the log Laplace scale of the log-depth error.
    prefill : the fill of the sparse map the network corrects, ``linear`` or ``nearest``.
        Checkpoints written before these two settings existed have no uncertainty and the
        nearest pre-fill (``from_dict`` reads them so).
    """

    widths: tuple[int, ...] = field(default=(16, 32, 64, 96, 128))
    refine: int = 16
    uncertainty: bool = True
    prefill: str = "linear"

    def __post_init__(self) -> None:
        widths = tuple(self.widths)
        if len(widths) < 1 or any(isinstance(w, bool) or int(w) != w or w < 1 for w in widths):
            raise ConfigError(f"model widths must be positive integers, got {self.widths!r}")
        if isinstance(self.refine, bool) or int(self.refine) != self.refine or self.refine < 1:
            raise ConfigError(f"model refine width must be a positive integer, got {self.refine!r}")
        if self.prefill not in PREFILLS:
            raise ConfigError(f"model prefill must be one of {', '.join(PREFILLS)}, got {self.prefill!r}")
        if not isinstance(self.uncertainty, bool):
            raise ConfigError(f"model uncertainty must be true or false, got {self.uncertainty!r}")
        object.__setattr__(self, "widths", tuple(int(w) for w in widths))
        object.__setattr__(self, "refine", int(self.refine))

    def to_dict(self) -> dict:
        return {
            "widths": list(self.widths),
            "refine": self.refine,
            "uncertainty": self.uncertainty,
            "prefill": self.prefill,
        }

    @classmethod
    def from_dict(cls, data: dict) -> ModelConfig:
        unknown = set(data) - {f for f in asdict(cls())}
        if unknown:
            raise ConfigError(f"unknown model settings {sorted(unknown)}")
        default = cls()
        return cls(
            widths=tuple(data.get("widths", default.widths)),
            refine=data.get("refine", default.refine),
            uncertainty=data.get("uncertainty", False),
            prefill=data.get("prefill", "nearest"),
        )


def input_channels(config: ModelConfig) -> tuple[str, ...]:
    """The per-pixel input channels of a model with ``config``, in order."""
    if config.prefill == "nearest":
        return INPUT_CHANNELS
    return tuple(c.replace("nearest prefill", f"{config.prefill} prefill") for c in INPUT_CHANNELS)


def _conv(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


def sparse_scale(sparse: torch.Tensor) -> torch.Tensor:
    """(B, 1, 1, 1) median of the positive values of each (B, 1, H, W) sparse map.

    The lower median (``torch.nanmedian``) of the K values; every sample must have one.
    """
    values = torch.where(sparse > 0, sparse, torch.full_like(sparse, float("nan")))
    scale = values.flatten(1).nanmedian(dim=1).values
    if bool(torch.isnan(scale).any()):
        raise ShapeMismatchError("every sparse map of the batch needs at least one sample")
    return scale.view(-1, 1, 1, 1)


class DepthCompletionNet(nn.Module):
    """U-Net predicting dense metres from RGB, sparse depth, a pre-fill and distance.

    The encoder starts with a stride-2 convolution of the full-resolution inputs, so the
    U-Net itself runs from half resolution down; one full-resolution layer then joins its
    upsampled output with the inputs (sharp image and pre-fill edges) before the 1×1 head.
    """

    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        self.config = config or ModelConfig()
        widths = self.config.widths
        pyramid = len(PYRAMID_CHANNELS)
        channels = len(INPUT_CHANNELS)
        self.down = nn.ModuleList(
            _conv(channels if i == 0 else widths[i - 1], widths[i], stride=2) for i in range(len(widths))
        )
        self.encode = nn.ModuleList(_conv(w + pyramid, w) for w in widths)
        self.decode = nn.ModuleList(
            _conv(widths[i + 1] + widths[i], widths[i]) for i in range(len(widths) - 1)
        )
        self.refine = _conv(widths[0] + channels, self.config.refine)
        self.head = nn.Conv2d(self.config.refine, 1, 1)
        # start as the identity on the pre-fill: training only learns the correction
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)
        if self.config.uncertainty:
            self.uncertainty = nn.Sequential(
                _conv(self.config.refine + 1, UNCERTAINTY_WIDTH), nn.Conv2d(UNCERTAINTY_WIDTH, 1, 1)
            )
            nn.init.zeros_(self.uncertainty[1].weight)
            nn.init.constant_(self.uncertainty[1].bias, _INITIAL_LOG_SCALE)

    @property
    def multiple(self) -> int:
        """H and W of the input must be multiples of this."""
        return 2 ** len(self.config.widths)

    def forward(
        self, rgb: torch.Tensor, sparse: torch.Tensor, prefill: torch.Tensor, distance: torch.Tensor
    ) -> torch.Tensor:
        """(B, 1, H, W) dense depth in metres; see the module docstring for the inputs."""
        return self.distribution(rgb, sparse, prefill, distance)[0]

    def distribution(
        self, rgb: torch.Tensor, sparse: torch.Tensor, prefill: torch.Tensor, distance: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(depth, log_scale): (B, 1, H, W) metres and (B, 1, H, W) log Laplace scale of the
        log-depth error, clamped to :data:`LOG_SCALE_RANGE` (None without ``uncertainty``)."""
        self._check(rgb, sparse, prefill, distance)
        scale = sparse_scale(sparse)
        mask = (sparse > 0).to(sparse.dtype)
        log_sparse = torch.log(sparse.clamp_min(1e-6) / scale) * mask
        log_prefill = torch.log(prefill.clamp_min(1e-6) / scale)
        height, width = sparse.shape[-2:]
        spacing = torch.sqrt(height * width / mask.flatten(1).sum(1)).view(-1, 1, 1, 1)
        x = torch.cat([(rgb - RGB_MEAN) / RGB_STD, log_sparse, mask, log_prefill, distance / spacing], 1)
        skips, y = [], x
        numerator, support = log_sparse, mask
        for down, encode in zip(self.down, self.encode):
            numerator, support = F.avg_pool2d(numerator, 2), F.avg_pool2d(support, 2)
            covered = (support > 0).to(support.dtype)
            level = numerator / support.clamp_min(1e-12) * covered
            y = encode(torch.cat([down(y), level, covered], 1))
            skips.append(y)
        for i in reversed(range(len(self.decode))):
            y = F.interpolate(y, size=skips[i].shape[-2:], mode="bilinear", align_corners=False)
            y = self.decode[i](torch.cat([y, skips[i]], 1))
        y = F.interpolate(y, size=(height, width), mode="bilinear", align_corners=False)
        y = self.refine(torch.cat([y, x], 1))
        correction = self.head(y)
        depth = scale * torch.exp(log_prefill + correction)
        if not self.config.uncertainty:
            return depth, None
        # the uncertainty branch reads the depth's features and correction without training them
        log_scale = self.uncertainty(torch.cat([y.detach(), correction.detach()], 1))
        return depth, log_scale.clamp(*LOG_SCALE_RANGE)

    def _check(self, rgb, sparse, prefill, distance) -> None:
        if sparse.ndim != 4 or sparse.shape[1] != 1:
            raise ShapeMismatchError(f"sparse must be (B, 1, H, W), got {tuple(sparse.shape)}")
        b, _, h, w = sparse.shape
        for name, tensor, channels in (("rgb", rgb, 3), ("prefill", prefill, 1), ("distance", distance, 1)):
            if tuple(tensor.shape) != (b, channels, h, w):
                raise ShapeMismatchError(
                    f"{name} must be ({b}, {channels}, {h}, {w}), got {tuple(tensor.shape)}"
                )
        if h % self.multiple or w % self.multiple:
            raise ShapeMismatchError(
                f"input {w}x{h} is not a multiple of {self.multiple} on each side; pad it "
                "(geosparse.learn.pad_inputs) and crop the prediction back"
            )


def laplace_nll(depth: torch.Tensor, log_scale: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Mean Laplace negative log-likelihood of the log-depth error over the pixels with gt > 0.

    ``|log gt − log depth| / b + log b`` (the constant log 2 left out), b = exp(log_scale). The
    error is detached: the uncertainty channel learns how wrong the depth is without pulling the
    depth towards where it is easy to be sure. All (B, 1, H, W); depths in metres.
    """
    valid = gt > 0
    error = (torch.log(gt[valid]) - torch.log(depth[valid].clamp_min(1e-6))).abs().detach()
    log_b = log_scale[valid]
    return (error * torch.exp(-log_b) + log_b).mean()


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
