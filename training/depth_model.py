"""A light monocular 360 depth network: EfficientNet-Lite0 encoder (a larger Lite for its
cost: docs/results.md, the depth encoder's cost), U-Net-style decoder.

Equirectangular input of any H x 2H size with H a multiple of 32. Longitude is circular: the
input is padded by 32 columns each side with the opposite edge before the encoder (so the
+-180 degree seam is no border for the zero-padded EfficientNet convolutions), the features
are cropped back, and every decoder convolution pads circularly in longitude. The output is
depth in metres along the ray, ``exp`` of a predicted log-depth.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from training.backbone import LiteEncoder

SEAM_PAD = 32  # columns; a multiple of every encoder stride


class SeamConv(nn.Module):
    """3x3 convolution, circular padding in longitude (width), replicate in latitude."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, 3, padding=0, bias=False)
        self.norm = nn.BatchNorm2d(c_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = torch.cat([x[..., -1:], x, x[..., :1]], dim=3)
        x = F.pad(x, (0, 0, 1, 1), mode="replicate")
        return F.relu(self.norm(self.conv(x)), inplace=True)


class UpBlock(nn.Module):
    """Upsample x2, concatenate the skip feature, two seam-aware convolutions."""

    def __init__(self, c_in: int, c_skip: int, c_out: int) -> None:
        super().__init__()
        self.conv1 = SeamConv(c_in + c_skip, c_out)
        self.conv2 = SeamConv(c_out, c_out)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
        return self.conv2(self.conv1(torch.cat([x, skip], dim=1)))


class DepthNet(nn.Module):
    """Encoder (strides 2..32) + decoder to stride 2, bilinear to full size; (N, 1, H, W) metres."""

    def __init__(
        self,
        frozen_blocks: int = 5,
        width: int = 32,
        frozen_norms: bool = False,
        encoder: str = "lite0",
        pretrained: bool = True,
    ) -> None:
        super().__init__()
        self.frozen_norms = frozen_norms  # every batch norm in eval mode, also when training
        self.encoder = LiteEncoder(frozen_blocks, encoder, pretrained)
        c2, c4, c8, c16, c32 = self.encoder.channels
        self.reduce = nn.Conv2d(c32, 4 * width, 1)
        self.up16 = UpBlock(4 * width, c16, 3 * width)
        self.up8 = UpBlock(3 * width, c8, 2 * width)
        self.up4 = UpBlock(2 * width, c4, width)
        self.up2 = UpBlock(width, c2, width)
        self.head = nn.Conv2d(width, 1, 1)
        # log-depth bias so that an untrained net starts near 3 m
        nn.init.constant_(self.head.bias, 1.1)

    def train(self, mode: bool = True) -> DepthNet:
        super().train(mode)
        if self.frozen_norms:
            for m in self.modules():
                if isinstance(m, nn.modules.batchnorm._BatchNorm):
                    m.eval()
        return self

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.exp(self.log_depth(x))

    def log_depth(self, x: torch.Tensor, encoder_grad: bool = True) -> torch.Tensor:
        """Log-depth (N, 1, H, W); ``encoder_grad`` False: the encoder runs without gradient
        (a loss on the result trains the decoder only)."""
        padded = torch.cat([x[..., -SEAM_PAD:], x, x[..., :SEAM_PAD]], dim=3)
        with torch.set_grad_enabled(torch.is_grad_enabled() and encoder_grad):
            features = self.encoder(padded)
        strides = (2, 4, 8, 16, 32)
        f2, f4, f8, f16, f32 = (
            f[..., SEAM_PAD // s : f.shape[3] - SEAM_PAD // s]
            for f, s in zip(features, strides, strict=True)
        )
        y = self.up16(self.reduce(f32), f16)
        y = self.up8(y, f8)
        y = self.up4(y, f4)
        y = self.head(self.up2(y, f2))  # half resolution; log-depth is smooth enough to upsample
        return F.interpolate(y, scale_factor=2.0, mode="bilinear", align_corners=False)


def scale_invariant_loss(
    log_pred: torch.Tensor, depth: torch.Tensor, variance_weight: float = 0.85
) -> torch.Tensor:
    """Eigen's scale-invariant log loss over valid pixels (depth > 0), per image then averaged."""
    valid = depth > 0
    diff = torch.where(valid, log_pred - torch.log(depth.clamp_min(1e-6)), torch.zeros_like(depth))
    count = valid.sum(dim=(1, 2, 3)).clamp_min(1)
    mean = diff.sum(dim=(1, 2, 3)) / count
    mean_sq = (diff**2).sum(dim=(1, 2, 3)) / count
    return (mean_sq - variance_weight * mean**2).mean()


def gradient_loss(log_pred: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
    """L1 difference of horizontal (circular) and vertical log-depth gradients, valid pairs."""
    valid = depth > 0
    log_gt = torch.log(depth.clamp_min(1e-6))
    diff = log_pred - log_gt
    dx = diff - torch.roll(diff, 1, dims=3)
    vx = valid & torch.roll(valid, 1, dims=3)
    dy = diff[:, :, 1:] - diff[:, :, :-1]
    vy = valid[:, :, 1:] & valid[:, :, :-1]
    return (dx.abs() * vx).sum() / vx.sum().clamp_min(1) + (
        dy.abs() * vy
    ).sum() / vy.sum().clamp_min(1)
