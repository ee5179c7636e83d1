"""Tiny networks with known outputs, for the tests of the torch-module backend.

- ``MeanNet(rgb, sparse, mask)``: every pixel gets ``gain`` × the mean sparse depth, ``gain`` a
  parameter initialised to 0.5 (a checkpoint sets it); refuses H or W not a multiple of ``need``.
- ``RedNet(rgb, sparse)``: depth 10 + the first RGB channel as the network sees it / 100.
- ``FocalNet(sparse, K)`` / ``FocalNet4(sparse, intrinsics)``: depth fx / 10 everywhere.
- ``DictNet(rgb, sparse, mask)``: ``{"pred": MeanNet's output, "confidence": ...}``.
"""

from __future__ import annotations

import torch
from torch import nn


class MeanNet(nn.Module):
    def __init__(self, need: int = 1):
        super().__init__()
        self.gain = nn.Parameter(torch.tensor(0.5))
        self.need = need

    def forward(self, rgb, sparse, mask):
        assert rgb.shape[1] == 3 and sparse.shape[1] == mask.shape[1] == 1
        if rgb.shape[2] % self.need or rgb.shape[3] % self.need:
            raise ValueError(f"H and W must be multiples of {self.need}, got {tuple(rgb.shape)}")
        mean = sparse.sum(dim=(2, 3), keepdim=True) / mask.sum(dim=(2, 3), keepdim=True)
        return self.gain * mean.expand_as(sparse)


class PaddedMeanNet(MeanNet):
    def __init__(self):
        super().__init__(need=8)


class RedNet(nn.Module):
    def forward(self, rgb, sparse):
        return 10 + rgb[:, :1] / 100


class FocalNet(nn.Module):
    def forward(self, sparse, K):
        return (K[:, 0, 0] / 10).view(-1, 1, 1, 1).expand_as(sparse).contiguous()


class FocalNet4(nn.Module):
    def forward(self, sparse, intrinsics):
        return (intrinsics[:, 0] / 10).view(-1, 1, 1, 1).expand_as(sparse).contiguous()


class DictNet(MeanNet):
    def forward(self, rgb, sparse, mask):
        pred = super().forward(rgb, sparse, mask)
        return {"pred": pred, "confidence": torch.ones_like(pred)}


class Flat(nn.Module):
    def forward(self, rgb, sparse):
        return sparse[:, 0]  # (B, H, W): the channel dimension missing
