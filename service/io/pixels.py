"""Pixel formats: any decoded image to RGB uint8, and resizing (area when shrinking).

Channel order is RGB(A) everywhere in this project; 16-bit values scale by 255/65535 and float
values are taken as 0..1.
"""

from __future__ import annotations

import cv2
import numpy as np


def to_rgb8(image: np.ndarray) -> np.ndarray:
    """RGB uint8 (H, W, 3) from grey, RGB or RGBA images of dtype uint8, uint16 or float32.

    Alpha is dropped; 16-bit values are scaled by 255/65535; float values are taken as 0..1.
    """
    if image.ndim == 2:
        image = image[:, :, None]
    if image.ndim != 3 or image.shape[2] not in (1, 2, 3, 4):
        raise ValueError(f"expected a grey, RGB or RGBA image. Got shape {image.shape}.")
    channels = image.shape[2]
    colour = image[:, :, :3] if channels >= 3 else image[:, :, :1]
    if image.dtype == np.uint8:
        out = colour
    elif image.dtype == np.uint16:
        out = np.rint(colour.astype(np.float32) * np.float32(255.0 / 65535.0)).astype(np.uint8)
    elif image.dtype == np.float32:
        out = np.rint(np.clip(colour, 0.0, 1.0) * 255.0).astype(np.uint8)
    else:
        raise ValueError(f"image dtype must be uint8, uint16 or float32. Got {image.dtype}.")
    if out.shape[2] == 1:
        out = np.repeat(out, 3, axis=2)
    return np.ascontiguousarray(out)


def resize_image(image: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """Resize to (height, width): area interpolation when shrinking, bilinear when enlarging."""
    height, width = hw
    if image.shape[:2] == (height, width):
        return image
    shrinking = image.shape[0] >= height and image.shape[1] >= width
    flag = cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR
    return cv2.resize(image, (width, height), interpolation=flag)
