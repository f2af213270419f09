"""The one preprocessing path shared by training and inference.

Every model input goes: any decoded panorama -> ``model_input`` (``pixels.to_rgb8``, then
``pixels.resize_image`` to the manifest's size, area when shrinking) -> ``normalise`` (float32
NCHW, or NHWC where a manifest says so, ``(x / 255 - mean) / std``). Training code imports
these functions; it never writes its own.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from service.io import pixels

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def normalise(
    images: np.ndarray,
    mean: Sequence[float] = IMAGENET_MEAN,
    std: Sequence[float] = IMAGENET_STD,
    layout: str = "NCHW",
) -> np.ndarray:
    """(N, H, W, 3) or (H, W, 3) uint8 RGB -> (N, 3, H, W) float32 (``layout`` NCHW) or
    (N, H, W, 3) (NHWC), (x / 255 - mean) / std."""
    batch = images[None] if images.ndim == 3 else images
    x = batch.astype(np.float32) * np.float32(1.0 / 255.0)
    x -= np.asarray(mean, np.float32)
    x /= np.asarray(std, np.float32)
    return x if layout == "NHWC" else np.ascontiguousarray(x.transpose(0, 3, 1, 2))


def model_input(image: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """Any decoded panorama -> RGB uint8 at a model's input size ``hw`` (area when shrinking)."""
    return pixels.resize_image(pixels.to_rgb8(image), hw)
