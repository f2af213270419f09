"""VectorUp, AnglesUp and AxisUp: one backbone, three output parametrisations.

VectorUp (paper, section III-A) regresses three numbers normalised to a unit vector, loss
||v/|v| - v_gt||^2 = 2(1 - cos). AnglesUp (Deep360Up style) regresses the polar angle in
[0, 180) and the azimuth in [0, 360), both scaled to [0, 1), with a mean squared error: the
circularity problem is real. AxisUp decides which of the six signed axes of a panorama aligned
with a room frame points up (like telling a photo's 0/90/180/270 degree turn): its logits are
the spherical head's vector V projected on the axes, V . a for a in ``AXES`` order (+x, -x, +y,
-y, +z, -z), trained with cross-entropy; the exported graph gives their softmax.

VectorUp's regression layer can read the feature map in two ways:
- ``gap``: global average pooling + a linear layer with three outputs (the paper's head);
- ``sphere``: a 1x1 convolution gives, at every feature cell, three numbers in that cell's
  local frame (east, north, outward direction, from ``sphere.equirect_directions``), and the
  head sums them over the sphere weighted by the cells' solid angle. It is still one linear
  layer with three outputs, but it knows where each cell looks: shifting the features by whole
  cells turns its output about z exactly as the same yaw turns the true up vector.
  Each cell's own term, turned into the global frame, is an up-vector estimate by itself:
  training can supervise every cell (``cell_vector_loss``), a dense up field in the manner of
  Perspective Fields (Jin et al., CVPR 2023), which gives h x w signals per image instead of one.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from service.geometry import sphere
from training.backbone import LiteEncoder


def cell_frames(feature_hw: tuple[int, int]) -> torch.Tensor:
    """(3, 3, h, w): for each cell of an h x w equirectangular feature grid, the unit vectors
    east, north and outward (rows of the 3x3), each weighted by the cell's cos(latitude)."""
    d = sphere.equirect_directions(*feature_hw)
    north = sphere.UP - d[..., 2:3] * d
    north /= np.linalg.norm(north, axis=-1, keepdims=True)
    east = np.cross(north, d)
    weight = np.sqrt(np.clip(1.0 - d[..., 2:3] ** 2, 0.0, None))
    frames = np.stack([east, north, d], axis=-2) * weight[..., None] / weight.sum()
    return torch.from_numpy(frames.transpose(2, 3, 0, 1).astype(np.float32))


class SphericalHead(nn.Module):
    """Per-cell three-vectors in local frames, summed over the sphere: (N, C, h, w) -> (N, 3)."""

    def __init__(self, channels: int, feature_hw: tuple[int, int]) -> None:
        super().__init__()
        self.conv = nn.Conv2d(channels, 3, kernel_size=1)
        self.register_buffer("frames", cell_frames(feature_hw))

    def cells(self, features: torch.Tensor) -> torch.Tensor:
        """(N, 3, h, w): every cell's term in the global frame (summing them gives forward)."""
        local = self.conv(features)  # (N, 3, h, w): east, north, outward components
        return torch.einsum("nkhw,kjhw->njhw", local, self.frames)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.cells(features).sum(dim=(2, 3))


class UprightNet(nn.Module):
    """Encoder + global average pooling + dropout + one linear regression layer.

    ``kind`` "vector": output (N, 3) unit vectors. ``kind`` "angles": output (N, 2) degrees
    (polar, azimuth) in the exported graph; ``raw`` gives the [0, 1)-scaled training output.
    ``kind`` "axes": output (N, 6) probabilities of the six signed axes; ``raw`` gives V.
    """

    def __init__(
        self,
        kind: str = "vector",
        frozen_blocks: int = 5,
        dropout: float = 0.2,
        head: str | None = None,
        input_hw: tuple[int, int] = (160, 320),
    ) -> None:
        super().__init__()
        if kind not in ("vector", "angles", "axes"):
            raise ValueError(f"kind must be 'vector', 'angles' or 'axes'. Got {kind!r}.")
        head = head or ("gap" if kind == "angles" else "sphere")
        if head not in ("gap", "sphere") or (kind == "angles" and head != "gap"):
            raise ValueError(f"head must be 'gap' or 'sphere' ('gap' for angles). Got {head!r}.")
        self.kind, self.head = kind, head
        self.encoder = LiteEncoder(frozen_blocks)
        self.dropout = nn.Dropout(dropout)
        channels = self.encoder.channels[-1]
        if head == "sphere":
            with torch.no_grad():
                feature_hw = tuple(self.encoder.eval()(torch.zeros(1, 3, *input_hw))[-1].shape[2:])
            self.regressor = SphericalHead(channels, feature_hw)
        else:
            self.regressor = nn.Linear(channels, 3 if kind == "vector" else 2)
        self.register_buffer("angle_scale", torch.tensor([180.0, 360.0]))

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """The encoder's last feature map, after dropout: (N, 1280, h, w)."""
        return self.dropout(self.encoder(x)[-1])

    def raw(self, x: torch.Tensor) -> torch.Tensor:
        """The regression layer's output before normalisation / degree scaling."""
        features = self.features(x)
        if self.head == "sphere":
            return self.regressor(features)
        return self.regressor(features.mean(dim=(2, 3)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.raw(x)
        if self.kind == "vector":
            return unit(out)
        if self.kind == "axes":
            return torch.softmax(axis_logits(out), dim=1)
        return out * self.angle_scale

    def parameter_groups(self, lr_new: float, lr_pretrained: float) -> list[dict]:
        """Layer-dependent learning rates: the new regression layer and the pretrained rest."""
        pretrained = [p for p in self.encoder.parameters() if p.requires_grad]
        return [
            {"params": list(self.regressor.parameters()), "lr": lr_new},
            {"params": pretrained, "lr": lr_pretrained},
        ]


def unit(v: torch.Tensor, dim: int = 1) -> torch.Tensor:
    """``v`` normalised to unit length along ``dim``."""
    return v / v.norm(dim=dim, keepdim=True).clamp_min(1e-8)


def axis_logits(v: torch.Tensor) -> torch.Tensor:
    """(N, 3) -> (N, 6): v projected on +x, -x, +y, -y, +z, -z."""
    return torch.stack([v[:, 0], -v[:, 0], v[:, 1], -v[:, 1], v[:, 2], -v[:, 2]], dim=1)


def vector_loss(predicted_unit: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean of ||v/|v| - v_gt||^2 = 2(1 - cos theta)."""
    return ((predicted_unit - target) ** 2).sum(dim=1).mean()


def angles_loss(raw_scaled: torch.Tensor, target_scaled: torch.Tensor) -> torch.Tensor:
    """Mean squared error on (polar / 180, azimuth / 360), as Deep360Up regresses angles."""
    return ((raw_scaled - target_scaled) ** 2).sum(dim=1).mean()


def cell_vector_loss(cells: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean over cells and samples of 2(1 - cos) between each cell's unit vector and the label.

    ``cells``: (N, 3, h, w) from ``SphericalHead.cells``; ``target``: (N, 3) unit vectors.
    The cells' solid-angle weights are positive, so normalising removes them.
    """
    return ((unit(cells) - target[:, :, None, None]) ** 2).sum(dim=1).mean()
