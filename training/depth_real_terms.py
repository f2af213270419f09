"""Terms on real upright panoramas without depth, beside the supervised synthetic loss.

- **Rotation consistency**: the model's own depth of an upright real panorama (no
  gradient), turned by a yaw by any angle and a small tilt (``depth_data.small_tilt_rotation``,
  depth-safe) and mirrored half of the time, is the target of the model on the same panorama
  transformed the same way (scale-invariant loss): what a rotation or a mirror does to the
  panorama, it must do to the depth (the transforms of ``depth_real.rotation_consistency``).
- **Planes**: in indoor panoramas, ``log(d sin|lat|)`` in the floor and ceiling bands of
  ``service.evaluation.depth_real`` should be one constant each: the mean absolute deviation
  from its median, each pixel's deviation clamped at ``trim`` (log units) when it is above 0,
  so that furniture, lamps and walls in the band are left alone and only pixels near the plane
  are pulled.

Only the ``fit`` part of the training split is used (``datasets.selection_fold``), so that the
selection fold and the validation split measure these terms on panoramas they never saw.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from service.evaluation import datasets, poses
from service.evaluation.depth_real import CEILING_LAT_DEG, FLOOR_LAT_DEG, latitude_band
from service.geometry import resample, sphere
from service.inference import preprocess
from service.io import pixels
from training.depth_data import small_tilt_rotation
from training.depth_model import DepthNet, scale_invariant_loss


@dataclass(frozen=True)
class RealPanoramas:
    """``rgb`` (N, H, 2H, 3) uint8 upright panoramas; ``indoor`` (N,) bool."""

    rgb: np.ndarray
    indoor: np.ndarray

    def __len__(self) -> int:
        return len(self.rgb)


def load_real(data_dirs: list[str | Path], height: int) -> RealPanoramas:
    """The ``fit`` panoramas of ``data_dirs`` at ``height`` x ``2 * height``."""
    train, _ = datasets.split_real(datasets.real_panoramas(*data_dirs))
    fit, _ = datasets.selection_fold(train)
    rgb = [pixels.resize_image(poses.load_rgb_panorama(p.path), (height, 2 * height)) for p in fit]
    return RealPanoramas(np.stack(rgb), np.array([p.kind == "indoor" for p in fit]))


def plane_loss(log_depth: torch.Tensor, trim: float = 0.0) -> torch.Tensor:
    """Mean |log(d sin|lat|) - its median| in the floor and ceiling bands, (N, 1, H, W) input;
    ``trim`` > 0 clamps each deviation there (no gradient beyond it)."""
    terms = []
    for band in (FLOOR_LAT_DEG, CEILING_LAT_DEG):
        rows, log_sin = latitude_band(log_depth.shape[2], band)
        log_sin = torch.from_numpy(log_sin.astype(np.float32)).to(log_depth.device)
        log_h = log_depth[:, 0, torch.from_numpy(rows)] + log_sin[:, None]
        flat = log_h.flatten(1)
        median = flat.detach().median(dim=1, keepdim=True).values
        deviation = (flat - median).abs()
        terms.append((deviation.clamp(max=trim) if trim > 0 else deviation).mean())
    return torch.stack(terms).mean()


def real_terms(
    model: DepthNet,
    real: RealPanoramas,
    rng: np.random.Generator,
    batch_size: int,
    max_tilt_deg: float,
    device: str,
    decoder_only: bool = False,
    plane_trim: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """(rotation consistency, plane loss) on ``batch_size`` real panoramas with a random yaw
    and mirror; the plane loss is 0 when the batch holds no indoor panorama. ``decoder_only``:
    the encoder sees the real panoramas without gradient, so the terms train the decoder;
    ``plane_trim``: see ``plane_loss``."""
    index = rng.choice(len(real), batch_size, replace=False)
    upright, moved, transforms = [], [], []
    for i in index:
        image = np.roll(real.rgb[i], int(rng.integers(real.rgb.shape[2])), axis=1)
        if rng.random() < 0.5:
            image = image[:, ::-1]
        image = np.ascontiguousarray(image)
        yaw = sphere.yaw_matrix(rng.uniform(0.0, 2.0 * np.pi))
        rotation = small_tilt_rotation(rng, max_tilt_deg) @ yaw
        mirror = bool(rng.random() < 0.5)
        turned = resample.rotate(image, rotation)
        upright.append(image)
        moved.append(np.ascontiguousarray(turned[:, ::-1]) if mirror else turned)
        transforms.append((rotation, mirror))
    x = torch.from_numpy(preprocess.normalise(np.stack(upright + moved))).to(device)
    log_depth = model.log_depth(x, encoder_grad=not decoder_only)
    log_upright, log_moved = log_depth[:batch_size], log_depth[batch_size:]
    teacher = torch.exp(log_upright.detach())[:, 0].cpu().numpy()
    targets = []
    for depth, (rotation, mirror) in zip(teacher, transforms, strict=True):
        target = resample.rotate_depth(np.ascontiguousarray(depth), rotation)
        targets.append(target[:, ::-1] if mirror else target)
    target = torch.from_numpy(np.stack(targets)[:, None]).to(device)
    consistency = scale_invariant_loss(log_moved, target)
    indoor = torch.from_numpy(real.indoor[index]).to(device)
    if bool(indoor.any()):
        plane = plane_loss(log_upright[indoor], plane_trim)
    else:
        plane = log_depth.sum() * 0.0
    return consistency, plane
